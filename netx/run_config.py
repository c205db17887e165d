"""The CPU run configuration of every Lava run of a netx SDNN here: fixed point, and one SigmaDelta model."""

from __future__ import annotations

from neuroflyer.netx.sigma_delta import DEFAULT_MODEL, is_corrected


def sim_config(sigma_delta: str = DEFAULT_MODEL, extra: dict | None = None):
    """``Loihi2SimCfg`` on the fixed-point CPU models, with the SigmaDelta model chosen by name.

    Args:
        sigma_delta: ``chip`` keeps lava 0.10.0's stock ``PySigmaDeltaModelFixed``; ``corrected`` selects
            ``PySigmaDeltaModelFixedCorrected`` (lava PR #875, merged after 0.10.0) for ``SigmaDelta``.
        extra: more ``{Process class: ProcessModel class}`` exceptions (ring buffers, injectors, ...).
    """
    from lava.magma.core.run_configs import Loihi2SimCfg
    from lava.proc.sdn.process import SigmaDelta

    exceptions = {}
    if is_corrected(sigma_delta):
        from neuroflyer.netx.lava_models import PySigmaDeltaModelFixedCorrected

        exceptions[SigmaDelta] = PySigmaDeltaModelFixedCorrected
    exceptions.update(extra or {})
    return Loihi2SimCfg(select_tag="fixed_pt", exception_proc_model_map=exceptions)
