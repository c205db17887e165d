"""The CPU run configuration of every Lava run of a netx SDNN here: fixed point, and one SigmaDelta model."""

from __future__ import annotations


def sim_config(corrected: bool = True, extra: dict | None = None):
    """``Loihi2SimCfg`` on the fixed-point CPU models, with the project's drift-corrected SigmaDelta.

    Args:
        corrected: select ``PySigmaDeltaModelFixedCorrected`` (lava PR #875, merged after 0.10.0) for
            ``SigmaDelta``; False keeps lava 0.10.0's stock model.
        extra: more ``{Process class: ProcessModel class}`` exceptions (ring buffers, injectors, ...).
    """
    from lava.magma.core.run_configs import Loihi2SimCfg
    from lava.proc.sdn.process import SigmaDelta

    exceptions = {}
    if corrected:
        from neuroflyer.netx.lava_models import PySigmaDeltaModelFixedCorrected

        exceptions[SigmaDelta] = PySigmaDeltaModelFixedCorrected
    exceptions.update(extra or {})
    return Loihi2SimCfg(select_tag="fixed_pt", exception_proc_model_map=exceptions)
