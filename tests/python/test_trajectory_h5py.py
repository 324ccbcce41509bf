#!/usr/bin/python3
"""Reads a granflow run's trajectory.h5 the way a physicist would, with Debian's h5py.

Usage: test_trajectory_h5py.py RUN_DIR

RUN_DIR must be a finished run with several segments. The test
  1. reads it from another working directory (grain velocity series, observables, frame steps,
     H5MD metadata, box, diameters);
  2. copies the run directory elsewhere with `cp -r`, REMOVES THE ORIGINAL RUN_DIR, and repeats
     the reads on the copy (the virtual datasets' relative source paths must still resolve), which
     must give the same values;
  3. deletes one segment file of the copy and checks that /particles/bulk/position/step then reads
     the fill value -1 for exactly that segment's frames, without raising, so a reader that checks
     for fill values detects the gap, and that the README's check of the segment files beside
     trajectory.h5 names it, also from a working directory that holds a segment of that name.
Exit status 0 on success, 1 on a failed check.
"""
import os
import pwd
import shutil
import subprocess
import sys
import tempfile
import traceback

import h5py
import numpy as np

FILL_STEP = -1
HERE = os.path.dirname(os.path.abspath(__file__))
COMPARE = os.path.join(HERE, "..", "fault", "compare_trajectories.py")


def text(x):
    return x.decode() if isinstance(x, bytes) else str(x)


def read_and_check(run_dir):
    """All the reads of step 1; returns the values read, for comparison with a later read."""
    path = os.path.join(run_dir, "trajectory.h5")
    out = {}
    with h5py.File(path, "r") as f:
        # H5MD metadata.
        assert "version" in f["/h5md"].attrs, "/h5md has no attribute 'version'"
        assert list(np.ravel(f["/h5md"].attrs["version"])) == [1, 1], f["/h5md"].attrs["version"]
        # H5MD's required author: the user who wrote it (full name, or else login name).
        author = text(f["/h5md/author"].attrs["name"])
        try:
            me = pwd.getpwuid(os.geteuid())
            names = (me.pw_gecos.split(",")[0], me.pw_name)
        except KeyError:  # (a uid without an account)
            names = (f"uid {os.geteuid()}",)
        assert author in names, (author, names)
        assert text(f["/h5md/creator"].attrs["name"]) == "granflow", f["/h5md/creator"].attrs["name"]
        assert "hash" in f["/parameters"].attrs, "/parameters has no attribute 'hash'"
        out["hash"] = text(f["/parameters"].attrs["hash"])
        assert out["hash"], "empty parameter hash"

        # The units docs/STORAGE.md lists, each as the dataset's `unit` attribute.
        units = {"/parameters/time_step": "sqrt(m/k_n)", "/particles/bulk/diameter": "D",
                 "/particles/bulk/mass": "m", "/particles/bulk/box/edges": "D",
                 "/particles/bulk/position/time": "sqrt(m/k_n)", "/particles/bulk/position/value": "D",
                 "/particles/bulk/velocity/value": "D sqrt(k_n/m)",
                 "/particles/bulk/angular_velocity/value": "sqrt(k_n/m)",
                 "/particles/walls/position/value": "D", "/particles/walls/velocity/value": "D sqrt(k_n/m)",
                 "/granflow/wall_grains/diameter": "D", "/granflow/wall_grains/offset": "D",
                 "/observables/velocity_profile/value": "D sqrt(k_n/m)"}
        for name, unit in units.items():
            assert "unit" in f[name].attrs, f"{name} has no unit attribute"
            assert text(f[name].attrs["unit"]) == unit, (name, f[name].attrs["unit"])

        # The strains the protocol resolved (run.ini may say "auto"): the frames lie frame_strain apart.
        for name in ("pre_strain", "sample_strain", "frame_strain", "production_strain"):
            assert f["/parameters/" + name][()] > 0, name
        frame_strains = f["/particles/bulk/position/strain"][:]
        if frame_strains.size > 1:
            spacing = np.diff(frame_strains)
            assert np.allclose(spacing, f["/parameters/frame_strain"][()], rtol=1e-9, atol=0), (
                spacing[:3], f["/parameters/frame_strain"][()])

        # Each particles group's elements are of its own particles: the walls' group holds the two
        # walls, the wall grains lie outside /particles.
        assert f["/particles/walls/position/value"].shape[1:] == (2, 2), f["/particles/walls/position/value"].shape
        assert "diameter" not in f["/particles/walls"] and "grain_offset" not in f["/particles/walls"]
        assert f["/granflow/wall_grains/offset"].shape == (f["/granflow/wall_grains/diameter"].shape[0], 2)

        box = f["/particles/bulk/box"]
        # (H5MD 1.1: dimension is Integer[], a scalar: h5py gives a number, not an array)
        assert np.shape(box.attrs["dimension"]) == () and int(box.attrs["dimension"]) == 2, box.attrs["dimension"]
        boundary = [text(b).rstrip("\0") for b in np.ravel(box.attrs["boundary"])]
        assert boundary == ["periodic", "none"], boundary

        vel_ds = f["/particles/bulk/velocity/value"]
        frames, grains, dim = vel_ds.shape
        assert dim == 2, vel_ds.shape
        assert frames > 0, "no frames"
        out["frames"] = frames
        # Relative source paths are what lets a run directory be moved.
        for vs in vel_ds.virtual_sources():
            assert not os.path.isabs(vs.file_name), f"absolute VDS source path {vs.file_name}"

        diameter = f["/particles/bulk/diameter"][:]
        assert diameter.shape == (grains,), (diameter.shape, grains)
        assert np.all(np.isfinite(diameter)) and np.all(diameter > 0), "bad diameters"
        # Each run.ini entry is an attribute of its value's type, as a user would read it.
        params = f["/parameters"].attrs
        assert isinstance(params["grains"], np.integer), repr(params["grains"])
        assert int(params["grains"]) == grains, (params["grains"], grains)
        assert isinstance(params["mu-p"], np.floating) and 0 <= params["mu-p"] < 10, repr(params["mu-p"])
        assert isinstance(params["inertial-number"], np.floating), repr(params["inertial-number"])
        assert text(params["pre-strain"]) == "auto" or isinstance(params["pre-strain"], np.floating)
        out["diameter"] = diameter

        g = grains // 2
        v = f["/particles/bulk/velocity/value"][:, g, :]
        assert v.shape == (frames, 2), v.shape
        assert np.all(np.isfinite(v)), f"grain {g}: non-finite velocity"
        assert np.any(v != 0), f"grain {g}: velocity identically zero"
        out["velocity"] = v

        steps = f["/particles/bulk/position/step"][:]
        assert steps.shape == (frames,), steps.shape
        assert not np.any(steps == FILL_STEP), "fill values in the frame steps of a complete run"
        d = np.diff(steps)
        assert np.all(d > 0), "frame steps not strictly increasing"
        assert np.all(d == d[0]), f"frame spacing not constant: {np.unique(d)}"
        for name in ("velocity", "angular_velocity", "image"):
            assert np.array_equal(f[f"/particles/bulk/{name}/step"][:], steps), name
        out["frame_steps"] = steps
        t = f["/particles/bulk/position/time"][:]
        assert t.shape == (frames,) and np.all(np.diff(t) > 0), "frame times not increasing"

        mu = f["/observables/mu/value"][:]
        s_step = f["/observables/strain/step"][:]
        s_value = f["/observables/strain/value"][:]
        assert mu.ndim == 1 and mu.shape == s_step.shape == s_value.shape, (mu.shape, s_step.shape)
        assert mu.size > 0, "no samples"
        assert np.all(np.isfinite(mu)) and np.all(np.isfinite(s_value)), "non-finite observables"
        ds = np.diff(s_step)
        assert np.all(ds > 0), "sample steps not strictly increasing"
        assert np.all(ds == ds[0]), f"sample spacing not constant: {np.unique(ds)}"
        assert np.all(np.diff(s_value) > 0), "strain not increasing"
        assert np.array_equal(f["/observables/mu/step"][:], s_step), "mu and strain sampled at different steps"
        out["mu"], out["strain_step"], out["strain"] = mu, s_step, s_value
    return out


def checksum(a):
    """docs/STORAGE.md: the sums mod 2^64 of (2 i + 1) b_i and (2 i + 1) rotl(b_i, 32) over the
    elements in row-major order, b_i an element's bit pattern as an unsigned integer of its size."""
    b = a.view(np.uint64 if a.dtype.itemsize == 8 else np.uint32).astype(np.uint64).ravel()
    w = np.uint64(2) * np.arange(b.size, dtype=np.uint64) + np.uint64(1)
    r = (b << np.uint64(32)) | (b >> np.uint64(32))
    return [int((w * b).sum(dtype=np.uint64)), int((w * r).sum(dtype=np.uint64))]


def check_segment_checksums(run_dir):
    """Each segment dataset's granflow_checksum attribute, computed here independently of
    granflow's reader."""
    checked = 0
    seg_dir = os.path.join(run_dir, "segments")
    for name in sorted(os.listdir(seg_dir)):
        with h5py.File(os.path.join(seg_dir, name), "r") as f:
            datasets = []
            f.visititems(lambda path, obj: datasets.append(obj) if isinstance(obj, h5py.Dataset) else None)
            for ds in datasets:
                assert "granflow_checksum" in ds.attrs, f"{name} {ds.name}: no checksum"
                stored = [int(x) for x in ds.attrs["granflow_checksum"]]
                assert checksum(ds[()]) == stored, f"{name} {ds.name}: checksum differs"
                checked += 1
    assert checked > 0, "no segment datasets"
    return checked


def same(a, b):
    assert a.keys() == b.keys()
    for k in a:
        x, y = a[k], b[k]
        if isinstance(x, np.ndarray):
            assert x.shape == y.shape and x.dtype == y.dtype and x.tobytes() == y.tobytes(), f"{k} changed"
        else:
            assert x == y, f"{k}: {x} vs {y}"


def segment_frames(run_dir):
    """(source file, first frame, last frame) for every segment holding frames."""
    with h5py.File(os.path.join(run_dir, "trajectory.h5"), "r") as f:
        out = []
        for vs in f["/particles/bulk/position/step"].virtual_sources():
            start, end = vs.vspace.get_select_bounds()
            out.append((vs.file_name, int(start[0]), int(end[0])))
    return out


def missing_segments(run_dir):
    """The README's check: the segment files trajectory.h5 maps that are not beside it."""
    with h5py.File(os.path.join(run_dir, "trajectory.h5"), "r") as f:
        names = {vs.file_name for path in ("/particles/bulk/velocity/value", "/observables/mu/value")
                 for vs in f[path].virtual_sources()}
    return sorted(n for n in names if not os.path.exists(os.path.join(run_dir, n)))


def main(argv):
    if len(argv) != 2:
        print(__doc__.strip(), file=sys.stderr)
        return 2
    run_dir = os.path.abspath(argv[1])
    assert os.path.isfile(os.path.join(run_dir, "trajectory.h5")), f"no trajectory.h5 in {run_dir}"
    with tempfile.TemporaryDirectory(prefix="granflow-h5py-") as tmp:
        elsewhere = os.path.join(tmp, "cwd")
        os.mkdir(elsewhere)
        os.chdir(elsewhere)  # not the run directory nor its parent

        first = read_and_check(run_dir)
        print(f"read {run_dir}: {first['frames']} frames, {first['mu'].size} samples")
        print(f"checksums of {check_segment_checksums(run_dir)} segment datasets match")

        moved = os.path.join(tmp, "moved", "run")
        os.makedirs(os.path.dirname(moved))
        subprocess.run(["cp", "-r", run_dir, moved], check=True)
        shutil.rmtree(run_dir)
        os.chdir(tmp)
        second = read_and_check(moved)
        same(first, second)
        print(f"read the moved copy {moved}: same values")

        segments = segment_frames(moved)
        assert len(segments) >= 2, f"need at least two segments with frames, have {segments}"
        name, lo, hi = segments[len(segments) // 2]
        assert missing_segments(moved) == [], missing_segments(moved)
        # (kept as another working directory's own segments/, below)
        standin = os.path.join(tmp, "standin")
        os.makedirs(os.path.join(standin, os.path.dirname(name)))
        shutil.copy(os.path.join(moved, name), os.path.join(standin, name))
        os.remove(os.path.join(moved, name))
        assert missing_segments(moved) == [name], missing_segments(moved)
        with h5py.File(os.path.join(moved, "trajectory.h5"), "r") as f:
            steps = f["/particles/bulk/position/step"][:]
            vel = f["/particles/bulk/velocity/value"][:, 0, :]
            fill_v = f["/particles/bulk/velocity/value"].fillvalue
        assert steps.shape == first["frame_steps"].shape
        missing = steps == FILL_STEP
        assert missing.any(), "a deleted segment must show as fill values -1 in the steps"
        expected = np.zeros_like(missing)
        expected[lo : hi + 1] = True
        assert np.array_equal(missing, expected), (
            f"fill values at frames {np.flatnonzero(missing)}, expected {lo}..{hi} ({name})")
        assert np.array_equal(steps[~missing], first["frame_steps"][~missing]), "other frames changed"
        gap = vel[lo : hi + 1]
        if np.isnan(fill_v):
            assert np.all(np.isnan(gap)), "velocity of the missing frames is not the fill value"
        else:
            assert np.all(gap == fill_v), "velocity of the missing frames is not the fill value"
        print(f"deleted {name}: frames {lo}..{hi} read as fill values ({int(missing.sum())} frames)")

        # From a working directory that holds a segment of that name (another run's, in practice),
        # HDF5 reads it in place of the missing one, so the steps' fill values need not show the
        # gap; the check of the files beside trajectory.h5 still names it.
        os.chdir(standin)
        with h5py.File(os.path.join(moved, "trajectory.h5"), "r") as f:
            substituted = not (f["/particles/bulk/position/step"][:] == FILL_STEP).any()
        assert missing_segments(moved) == [name], missing_segments(moved)
        # (docs/STORAGE.md and the README say HDF5 does this; if a later HDF5 does not, they must change)
        assert substituted, "HDF5 no longer reads a working directory's segment in place of a missing one"
        print(f"from a working directory with its own {name}: HDF5 read it in its place; the file check names it")
        os.chdir(tmp)

        if os.path.isfile(COMPARE):
            r = subprocess.run([sys.executable, COMPARE, moved, moved], capture_output=True, text=True)
            assert r.returncode == 1 and "fill values" in r.stdout, (
                f"compare_trajectories.py did not flag the missing segment:\n{r.stdout}{r.stderr}")
            print("compare_trajectories.py flags the missing segment")
    print("test_trajectory_h5py: OK")
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main(sys.argv))
    except AssertionError:
        traceback.print_exc()
        sys.exit(1)
