"""``neuroflyer finetune``'s work: a converted file in, a fine-tuned file out, with its history in the report."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from neuroflyer.netx.finetune.netx_file import layers_sha256, read_params, write_params
from neuroflyer.netx.finetune.train import FinetuneConfig, finetune
from neuroflyer.netx.sigma_delta import CORRECTED


def finetune_file(
    actor, src: str | Path, out: str | Path, cfg: FinetuneConfig | None = None, progress=print
) -> dict:
    """Fine-tune the converted file ``src`` against ``actor`` and write the result to ``out``.

    The file keeps the source's metadata (gain, scales, ramp, provenance); its report gains a ``finetune``
    block with the configuration, each round's validation figures and the source network's ``layers_sha256``
    (so the conversion it started from can be checked without the file). Returns that block.
    """
    cfg = cfg or FinetuneConfig()
    params, meta = read_params(src)
    result = finetune(actor, params, cfg, progress=progress)
    block = {
        "config": dataclasses.asdict(cfg),
        "history": result.history,
        "kept_round": result.kept_round,
        "source_layers_sha256": layers_sha256(src),
    }
    report = {**meta.report, "finetune": block}
    unverified = (
        "corrected_sigma_delta" if cfg.sigma_delta == CORRECTED else ""
    )  # trained on a CPU-only model
    write_params(
        result.params, meta, out, report=report, sigma_delta_model=cfg.sigma_delta, chip_unverified=unverified
    )
    return block
