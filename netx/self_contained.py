"""A netx file that reads nothing outside itself.

HDF5 lets a file take data from elsewhere: an external link (a group or dataset in another file), external
storage (a dataset's bytes in other raw files), a virtual dataset (mapped from other files' datasets), and
filters other than the built-in ones (HDF5 loads an unknown filter as a plugin library). With any of them the
sha256 of the netx file no longer pins the weights it holds, so ``check_self_contained(h5, path)`` refuses
them, and soft links too (a netx file has none, and a dangling or looping one only confuses the reader), with
one ``NetxError`` line naming the file and the object.
"""

from __future__ import annotations

from pathlib import Path

import h5py

from neuroflyer.netx.errors import NetxError

BUILTIN_FILTERS = frozenset({1, 2, 3, 4, 5, 6})
"""HDF5's own filters (deflate, shuffle, fletcher32, szip, nbit, scale-offset): no plugin is loaded for them."""


def check_self_contained(h5: h5py.File, path: str | Path) -> None:
    """Raise ``NetxError`` if ``h5`` (open) has an external or soft link, or a dataset with external or
    virtual storage or a plugin filter."""
    found: list[str] = []

    def visit(name: str, link) -> int | None:
        if isinstance(link, h5py.ExternalLink):
            found.append(f"{name!r} is an external link (to {link.filename}:{link.path})")
        elif isinstance(link, h5py.SoftLink):
            found.append(f"{name!r} is a soft link (to {link.path})")
        else:
            obj = h5.get(name)
            if isinstance(obj, h5py.Dataset):
                why = _dataset_storage(obj)
                if why:
                    found.append(f"dataset {name!r} {why}")
        return 1 if found else None  # the first one found ends the visit

    h5.visititems_links(visit)
    if found:
        raise NetxError(
            f"{path}: {found[0]}; a netx file must hold all its data itself (no external links, external or "
            "virtual storage, or plugin filters)"
        )


def _dataset_storage(ds: h5py.Dataset) -> str | None:
    if ds.is_virtual:
        return "is a virtual dataset (mapped from other files)"
    plist = ds.id.get_create_plist()
    if plist.get_external_count() > 0:
        name = plist.get_external(0)[0]
        shown = name.decode(errors="replace") if isinstance(name, bytes) else name
        return f"keeps its bytes in an external file ({shown})"
    for i in range(plist.get_nfilters()):
        code = plist.get_filter(i)[0]
        if code not in BUILTIN_FILTERS:
            return f"uses filter {code}, which HDF5 would load as a plugin"
    return None
