#!/usr/bin/python3
"""Compare the trajectories of two granflow runs value by value.

Usage: compare_trajectories.py [--prefix] A B

A and B are run directories (their trajectory.h5 is used) or trajectory files. Every dataset
outside /granflow (the segment bookkeeping, which legitimately differs between an uninterrupted
and an interrupted run) must exist in both files with the same shape, dtype and bytes (NaN-safe:
the raw bytes are compared). Datasets reachable under several names (hard links) are compared
under each name. Every `step` dataset must be free of the fill value -1, which marks frames or
samples whose segment file is missing.

With --prefix, B may be A cut short (a run stopped early, by a full disk say): a dataset of B
may have fewer rows than A's, and must then equal A's first rows.

Exit status: 0 identical, 1 differences (listed on stdout), 2 bad usage or unreadable input.
"""
import os
import sys

import h5py
import numpy as np

SKIP_TOP = "granflow"
FILL_STEP = -1


def trajectory_file(arg):
    if os.path.isdir(arg):
        return os.path.join(arg, "trajectory.h5")
    return arg


def dataset_names(group, prefix=""):
    """All dataset paths below `group`, following hard links (each name is listed)."""
    names = []
    for key in group:
        path = f"{prefix}/{key}"
        if path.lstrip("/").split("/")[0] == SKIP_TOP:
            continue
        link = group.get(key, getlink=True)
        if isinstance(link, h5py.ExternalLink):
            names.append(path)  # compared as a link target below
            continue
        obj = group.get(key)
        if obj is None:  # dangling soft link: keep the name so both sides must agree
            names.append(path)
        elif isinstance(obj, h5py.Group):
            names.extend(dataset_names(obj, path))
        elif isinstance(obj, h5py.Dataset):
            names.append(path)
    return names


def raw(ds):
    """A bytes image of a dataset's values that is equal iff the values are (NaN-safe)."""
    data = ds[()]
    arr = np.asarray(data)
    if arr.dtype.kind == "O":  # variable-length strings / objects: compare the values
        return repr([x for x in arr.ravel()]).encode()
    return arr.tobytes()


def describe(ds):
    return f"shape {ds.shape}, dtype {ds.dtype}"


def first_difference(a, b):
    """Where two numeric arrays of the same shape first differ (for the report)."""
    try:
        x, y = np.asarray(a[()]), np.asarray(b[()])
        if x.dtype.kind in "fiub" and x.shape == y.shape and x.ndim > 0:
            bx = x.view(np.uint8).reshape(x.shape + (-1,))
            by = y.view(np.uint8).reshape(y.shape + (-1,))
            diff = np.any(bx != by, axis=-1)
            idx = np.argwhere(diff)
            n = int(diff.sum())
            i = tuple(int(k) for k in idx[0])
            return f"{n} of {x.size} values differ, first at {i}: {x[i]!r} vs {y[i]!r}"
    except Exception as e:  # the report is best effort
        return f"(could not locate the difference: {e})"
    return "values differ"


def main(argv):
    prefix = "--prefix" in argv[1:]
    args = [a for a in argv[1:] if a != "--prefix"]
    if len(args) != 2:
        print(__doc__.strip(), file=sys.stderr)
        return 2
    fa, fb = trajectory_file(args[0]), trajectory_file(args[1])
    problems = []
    try:
        a, b = h5py.File(fa, "r"), h5py.File(fb, "r")
    except OSError as e:
        print(f"compare_trajectories: cannot open: {e}", file=sys.stderr)
        return 2
    with a, b:
        na, nb = set(dataset_names(a)), set(dataset_names(b))
        for n in sorted(na - nb):
            problems.append(f"{n}: only in {fa}")
        for n in sorted(nb - na):
            problems.append(f"{n}: only in {fb}")
        common = sorted(na & nb)
        shortened = 0
        for n in common:
            da, db = a.get(n), b.get(n)
            if not isinstance(da, h5py.Dataset) or not isinstance(db, h5py.Dataset):
                if type(da) is not type(db):
                    problems.append(f"{n}: object kinds differ ({type(da).__name__} vs {type(db).__name__})")
                continue
            cut_short = (prefix and da.dtype == db.dtype and da.ndim == db.ndim and da.ndim > 0
                         and db.shape[0] < da.shape[0] and db.shape[1:] == da.shape[1:])
            if cut_short:
                shortened += 1
                rows = db.shape[0]
                if rows > 0 and np.asarray(da[:rows]).tobytes() != np.asarray(db[()]).tobytes():
                    problems.append(f"{n}: the first {rows} rows differ from {fa}'s")
                continue
            if da.shape != db.shape or da.dtype != db.dtype:
                problems.append(f"{n}: {describe(da)} vs {describe(db)}")
                continue
            if raw(da) != raw(db):
                problems.append(f"{n}: {first_difference(da, db)}")
        for f, name, names in ((a, fa, na), (b, fb, nb)):
            for n in sorted(names):
                if n.rsplit("/", 1)[-1] != "step":
                    continue
                ds = f.get(n)
                if isinstance(ds, h5py.Dataset) and ds.dtype.kind in "iu":
                    steps = np.asarray(ds[()])
                    missing = int(np.count_nonzero(steps == FILL_STEP))
                    if missing:
                        problems.append(f"{n} in {name}: {missing} fill values {FILL_STEP} (missing segment)")
        checked = len(common)
    if problems:
        print(f"compare_trajectories: {len(problems)} problem(s) between {fa} and {fb}:")
        for p in problems:
            print(f"  {p}")
        return 1
    cut = f", {shortened} of them the first rows of A's" if prefix else ""
    print(f"compare_trajectories: {checked} datasets identical ({fa} vs {fb}{cut})")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
