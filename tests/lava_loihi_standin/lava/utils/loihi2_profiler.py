"""Stand-in for lava-loihi's profilers (tests only): they record how they were built and return fixed readings
(watts, microseconds), as the real ones do after a run."""

import numpy as np
from lava.magma.core.callback_fx import NxSdkCallbackFx


class _Profiler(NxSdkCallbackFx):
    def pre_run_callback(self, board=None, var_id_to_var_model_map=None):
        pass

    def post_run_callback(self, board=None, var_id_to_var_model_map=None):
        pass


class Loihi2Power(_Profiler):
    def __init__(self, num_steps=None, **kwargs):
        self.kwargs = {"num_steps": num_steps, **kwargs}
        self.total_power = np.array([1.20, 1.30])
        self.static_total_power = 0.80
        self.vdd_power, self.static_vdd_power = np.array([0.5]), 0.3
        self.vddm_power, self.static_vddm_power = np.array([0.6]), 0.4
        self.vddio_power, self.static_vddio_power = np.array([0.15]), 0.1


class Loihi2ExecutionTime(_Profiler):
    def __init__(self, t_start=None, t_end=None, buffer_size=None, bin_size=None, **kwargs):
        self.kwargs = {
            "t_start": t_start,
            "t_end": t_end,
            "buffer_size": buffer_size,
            "bin_size": bin_size,
            **kwargs,
        }
        self.avg_time_per_step = 250.0
        self.execution_time_per_step = np.array([20.0])
        self.management_time_per_step = np.array([5.0])
        self.host_time_per_step = np.array([225.0])
