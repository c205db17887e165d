"""The structure of an rsl-rl checkpoint, checked before anything is built from it.

A checkpoint ``neuroflyer train`` writes is a dict: ``model_state_dict`` (``std`` or ``log_std``, ``actor.*``,
``critic.*``: float tensors, the critic a chain obs -> h1 -> ... -> 1; a policy alone needs only the actor),
optionally ``optimizer_state_dict`` (Adam's ``param_groups`` and per-parameter ``state``), ``obs_norm_state_dict`` and
``critic_obs_norm_state_dict`` (rsl-rl's ``EmpiricalNormalization``), ``iter`` and ``infos``. Every tensor must
be floating point, of its expected shape and finite; every hyperparameter a finite number in range. Anything
else raises ``CheckpointError`` with one line naming the file, the entry and what was expected.
"""

from __future__ import annotations

import torch

from neuroflyer.envs import ACTION_DIM, OBS_DIM
from neuroflyer.errors import NeuroflyerError
from neuroflyer.numbers import is_int, is_number


class CheckpointError(NeuroflyerError, ValueError):
    """A policy checkpoint that is missing, unreadable or of the wrong architecture."""


ITER_MAX = 10**9
"""The largest iteration number a checkpoint may record."""
NORMALIZERS = ("obs_norm_state_dict", "critic_obs_norm_state_dict")


def check_structure(ckpt, path) -> None:
    """Raise ``CheckpointError`` unless ``ckpt`` (a loaded checkpoint) has the structure above; the optimiser's
    state, which only a resumed run reads, is ``check_optimizer``'s."""
    if not isinstance(ckpt, dict) or "model_state_dict" not in ckpt:
        raise CheckpointError(f"{path} is not an rsl-rl checkpoint (no 'model_state_dict')")
    model = ckpt["model_state_dict"]
    _check_model(model, path)
    for name in NORMALIZERS:
        if ckpt.get(name) is not None:
            _check_normalizer(ckpt[name], path, name)
    if "iter" in ckpt:
        it = ckpt["iter"]
        if not is_int(it) or not 0 <= it <= ITER_MAX:
            raise CheckpointError(f"{path}: 'iter' must be an integer in [0, {ITER_MAX}], got {_shown(it)}")
    infos = ckpt.get("infos")
    if infos is not None and not isinstance(infos, dict):
        raise CheckpointError(f"{path}: 'infos' must be a mapping, got {_shown(infos)}")


def _check_model(model, path) -> None:
    if not isinstance(model, dict) or not model:
        raise CheckpointError(f"{path}: 'model_state_dict' must be a mapping of tensors, got {_shown(model)}")
    for key, value in model.items():
        _tensor(value, path, f"model_state_dict[{key!r}]")
    unknown = [
        k for k in model if k not in ("std", "log_std") and not str(k).startswith(("actor.", "critic."))
    ]
    if unknown:
        raise CheckpointError(f"{path}: model_state_dict has an unknown entry {unknown[0]!r}")
    noise = [k for k in ("std", "log_std") if k in model]
    if len(noise) > 1:
        raise CheckpointError(f"{path}: model_state_dict has both 'std' and 'log_std'")
    for name in noise:
        std = model[name]
        if tuple(std.shape) != (ACTION_DIM,):
            raise CheckpointError(
                f"{path}: model_state_dict[{name!r}] has shape {tuple(std.shape)}, not ({ACTION_DIM},)"
            )
        if name == "std" and not bool((std > 0).all()):
            raise CheckpointError(f"{path}: the action noise 'std' must be above 0, got {std.tolist()}")
    if any(str(k).startswith("critic.") for k in model):
        _check_chain(model, "critic", 1, path)


def _check_chain(model: dict, prefix: str, n_out: int, path) -> None:
    """``prefix.0`` ... ``prefix.2k`` Linear layers from OBS_DIM inputs to ``n_out`` outputs, each layer's
    inputs the previous one's outputs."""
    keys = sorted(
        {
            int(k.split(".")[1])
            for k in model
            if k.startswith(f"{prefix}.") and k.count(".") == 2 and k.split(".")[1].isdigit()
        }
    )
    expected = {f"{prefix}.{i}.{p}" for i in keys for p in ("weight", "bias")}
    found = {k for k in model if k.startswith(f"{prefix}.")}
    if not keys or found != expected or keys != list(range(0, 2 * len(keys), 2)):
        raise CheckpointError(
            f"{path}: the {prefix} layers are not Linear layers {prefix}.0, {prefix}.2, ...: {sorted(found)}"
        )
    n_in = OBS_DIM
    for i in keys:
        w, b = model[f"{prefix}.{i}.weight"], model[f"{prefix}.{i}.bias"]
        if w.ndim != 2 or w.shape[1] != n_in or tuple(b.shape) != (w.shape[0],):
            raise CheckpointError(
                f"{path}: {prefix}.{i} has weight {tuple(w.shape)} and bias {tuple(b.shape)}; expected "
                f"({'h'}, {n_in}) and (h,)"
            )
        n_in = w.shape[0]
    if n_in != n_out:
        raise CheckpointError(f"{path}: the {prefix} ends in {n_in} outputs, not {n_out}")


def _check_normalizer(state, path, name: str) -> None:
    if not isinstance(state, dict):
        raise CheckpointError(f"{path}: {name!r} must be a mapping of tensors, got {_shown(state)}")
    for key in ("_mean", "_var", "_std"):
        if key not in state:
            raise CheckpointError(f"{path}: {name!r} lacks {key!r}")
        value = _tensor(state[key], path, f"{name}[{key!r}]")
        if value.numel() != OBS_DIM:
            raise CheckpointError(
                f"{path}: {name}[{key!r}] has shape {tuple(value.shape)}, not (1, {OBS_DIM})"
            )
        if key != "_mean" and not bool((value >= 0).all()):
            raise CheckpointError(f"{path}: {name}[{key!r}] has a negative entry")
    unknown = set(state) - {"_mean", "_var", "_std", "count"}
    if unknown:
        raise CheckpointError(f"{path}: {name!r} has an unknown entry {sorted(map(str, unknown))[0]!r}")
    if "count" in state:
        count = state["count"]
        count = count.item() if isinstance(count, torch.Tensor) and count.numel() == 1 else count
        if not is_number(count) or count < 0:
            raise CheckpointError(f"{path}: {name}['count'] must be a number >= 0, got {_shown(count)}")


def check_optimizer(opt, params: list, path) -> None:
    """Adam's state for the model's parameters ``params`` (in ``model_state_dict``'s order)."""
    if not isinstance(opt, dict) or not isinstance(opt.get("state"), dict):
        raise CheckpointError(f"{path}: 'optimizer_state_dict' must hold 'state' and 'param_groups'")
    groups = opt.get("param_groups")
    if not isinstance(groups, list) or not groups or not all(isinstance(g, dict) for g in groups):
        raise CheckpointError(
            f"{path}: optimizer 'param_groups' must be a list of mappings, got {_shown(groups)}"
        )
    indices = []
    for g in groups:
        ids = g.get("params")
        if not isinstance(ids, list) or not all(is_int(i) for i in ids):
            raise CheckpointError(f"{path}: an optimizer group's 'params' must be a list of indices")
        indices += ids
        _number_in(g.get("lr"), 0.0, 1.0, path, "optimizer lr", above_low=True)
        _number_in(g.get("eps", 1e-8), 0.0, 1.0, path, "optimizer eps", above_low=True)
        _number_in(g.get("weight_decay", 0), 0.0, 1.0, path, "optimizer weight_decay")
        betas = g.get("betas", (0.9, 0.999))
        if not isinstance(betas, tuple | list) or len(betas) != 2:
            raise CheckpointError(f"{path}: optimizer betas must be two numbers, got {_shown(betas)}")
        for beta in betas:
            _number_in(beta, 0.0, 1.0, path, "optimizer betas", high_open=True)
    if sorted(indices) != list(range(len(params))):
        raise CheckpointError(
            f"{path}: the optimizer's groups cover parameters {sorted(indices)[:20]}; the model has {len(params)}"
        )
    for index, state in opt["state"].items():
        if not is_int(index) or not 0 <= index < len(params) or not isinstance(state, dict):
            raise CheckpointError(
                f"{path}: optimizer state entry {_shown(index)} is not one of the model's parameters"
            )
        for key, value in state.items():
            where = f"optimizer state[{index}][{key!r}]"
            if key == "step":
                step = value.item() if isinstance(value, torch.Tensor) and value.numel() == 1 else value
                if not is_number(step) or step < 0:
                    raise CheckpointError(f"{path}: {where} must be a number >= 0, got {_shown(value)}")
                continue
            tensor = _tensor(value, path, where)
            if tensor.shape != params[index].shape:
                raise CheckpointError(
                    f"{path}: {where} has shape {tuple(tensor.shape)}; its parameter's is {tuple(params[index].shape)}"
                )


def _tensor(value, path, where: str) -> torch.Tensor:
    if not isinstance(value, torch.Tensor):
        raise CheckpointError(f"{path}: {where} must be a tensor, got {_shown(value)}")
    if not value.dtype.is_floating_point:
        raise CheckpointError(f"{path}: {where} must be floating point, got {value.dtype}")
    if value.ndim > 2 or value.numel() > 10**7:
        raise CheckpointError(f"{path}: {where} has shape {tuple(value.shape)}; expected at most a matrix")
    if not bool(torch.isfinite(value).all()):
        raise CheckpointError(f"{path}: {where} is not finite")
    return value


def _number_in(value, low, high, path, what: str, above_low=False, high_open=False) -> None:
    ok = is_number(value) and (value > low if above_low else value >= low)
    ok = ok and (value < high if high_open else value <= high)
    if not ok:
        bound = f"{'(' if above_low else '['}{low:g}, {high:g}{')' if high_open else ']'}"
        raise CheckpointError(f"{path}: {what} must be a finite number in {bound}, got {_shown(value)}")


def _shown(value) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."
