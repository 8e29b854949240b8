"""Every saved kind (GMM, TP-GMM, TP-HSMM, SEDS, LPV-DS, DMP, DemoSet) survives damaged and
hostile files.

Two fuzzers, both with hypothesis: byte mutations plus truncation of a valid file (mostly caught
by the zip layer's CRCs and headers), and structural mutations that rewrite a *valid* archive
with altered arrays or metadata (wrong shapes, dtypes, NaN, negative variances, missing
entries, odd JSON), which reach the loaders' own checks. A load either raises ``ValueError`` or
returns an object that works; never another exception, never pickle.
"""

import json
import pickle
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from compliant.cli import main
from compliant.data import DemoSet, load_npz, save_npz, two_frame_transport
from compliant.data.synthetic import point_to_point_3d
from compliant.models import DMP, GMM, LPVDS, SEDS, TPGMM, TPHSMM
from compliant.models.seds import SEDSConvergenceWarning
from compliant.skills import load_model

KINDS = ("GMM", "TPGMM", "TPHSMM", "SEDS", "LPVDS", "DMP", "DemoSet")
CLASSES = {
    "GMM": GMM,
    "TPGMM": TPGMM,
    "TPHSMM": TPHSMM,
    "SEDS": SEDS,
    "LPVDS": LPVDS,
    "DMP": DMP,
    "DemoSet": DemoSet,
}
FUZZ = settings(
    max_examples=60,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)


class _Files(dict):
    """File bytes by kind; a short repr keeps hypothesis' failure reports readable."""

    def __repr__(self) -> str:
        return f"<valid files: {', '.join(self)}>"


def _no_pickle(*args, **kwargs):
    raise AssertionError("a model file was unpickled")


@pytest.fixture(autouse=True)
def forbid_pickle(monkeypatch):
    # numpy unpickles object arrays through pickle.load; loading must never get there.
    monkeypatch.setattr(pickle, "load", _no_pickle)
    monkeypatch.setattr(pickle, "loads", _no_pickle)


@pytest.fixture(scope="module")
def valid_files(tmp_path_factory):
    """One small valid file of each kind, as bytes."""
    folder = tmp_path_factory.mktemp("valid")
    rng = np.random.default_rng(0)
    transport = two_frame_transport(n_demos=2, n_steps=30, random_state=0)
    X, lengths = transport.stack(("t", "x", "dx", "f"))
    A, b = transport.stack_frames(("t", "x", "dx", "f"))
    Xh, _ = transport.stack(("x", "dx", "f"))  # time-free: a TP-HSMM's layout
    Ah, bh = transport.stack_frames(("x", "dx", "f"))
    reach = point_to_point_3d(n_demos=3, n_steps=30, random_state=0)
    Xr, lr = reach.stack(("x",))
    dXr, _ = reach.stack(("dx",))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SEDSConvergenceWarning)
        seds = SEDS(n_components=2, max_iter=20).fit(Xr, dXr, lr)
    models = {
        "GMM": GMM(n_components=2, random_state=0).fit(rng.normal(size=(40, 2))),
        "TPGMM": TPGMM(n_components=2, random_state=0).fit(X, A, b, lengths),
        "TPHSMM": TPHSMM(n_components=2, random_state=0).fit(Xh, Ah, bh, lengths),
        "SEDS": seds,
        "LPVDS": LPVDS(n_components=2).fit(Xr, dXr, lr),
        "DMP": DMP(n_dims=3, n_basis=8).imitate(reach[0].t, reach[0].x),
        "DemoSet": transport,
    }
    out = _Files()
    for kind, model in models.items():
        path = folder / f"{kind}.npz"
        if kind == "DemoSet":
            model.save(path)
        else:
            model.save(path, info={"source": "fuzz", "starts": [[0.0, 0.0, 0.0]]})
        out[kind] = path.read_bytes()
    return out


def check_valid(kind: str, obj) -> None:
    """A loaded object must be usable: its basic queries run and give finite numbers."""
    assert isinstance(obj, CLASSES[kind])
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if kind == "GMM":
            assert np.all(np.isfinite(obj.score_samples(obj.means_)))
        elif kind == "TPGMM":
            d = obj.n_features_in_
            A = np.broadcast_to(np.eye(d), (obj.n_frames_, d, d))
            gmm = obj.product(A, np.zeros((obj.n_frames_, d)))
            assert np.all(np.isfinite(gmm.score_samples(gmm.means_)))
        elif kind == "TPHSMM":
            d = obj.n_features_in_
            A = np.broadcast_to(np.eye(d), (obj.n_frames_, d, d))
            b = np.zeros((obj.n_frames_, d))
            gmm = obj.product(A, b)
            assert np.all(np.isfinite(gmm.score_samples(gmm.means_)))
            # The phase filter over the states' own means, and open loop: activations.
            for h in (obj.filter(gmm.means_, A, b), obj.activation(3)):
                assert np.all(np.isfinite(h)) and np.allclose(h.sum(axis=1), 1.0)
        elif kind == "SEDS":
            top = np.linalg.eigvalsh(obj.A_ + np.swapaxes(obj.A_, 1, 2)).max()
            assert top < 0
            d = obj.n_features_in_
            assert np.all(np.isfinite(obj.predict(obj.means_[:, :d])))
            assert np.all(np.isfinite(obj.position_covariance(obj.means_[:, :d])))
        elif kind == "LPVDS":
            assert np.all(obj.lyapunov_eigenvalues_ < 0)
            assert np.all(np.isfinite(obj.predict(obj.means_)))
            assert np.all(np.isfinite(obj.position_covariance(obj.means_)))
        elif kind == "DMP":
            # A fixed short horizon: a mutated duration must not make the check itself huge.
            _, Y, _, _ = obj.rollout(dt=0.05, duration=1.0, horizon=1.0)
            assert Y.shape == (21, obj.n_dims)
        else:
            X, lengths = obj.stack(("t", "x", "dx"))
            assert np.all(np.isfinite(X)) and lengths.sum() == len(X)


def load_both(kind: str, path) -> None:
    """``Kind.load`` and :func:`load_model` raise ValueError or give a valid object, and
    ``compliant show`` (which also reads the file's free-form info) exits 0 or 2."""
    for loader in (CLASSES[kind].load, load_model):
        try:
            obj = loader(path)
        except ValueError:
            continue
        check_valid(kind, obj)
    assert main(["show", str(path)]) in (0, 2)


@FUZZ
@given(data=st.data(), kind=st.sampled_from(KINDS))
def test_byte_mutations_and_truncations_load_or_raise_value_error(
    valid_files, tmp_path, data, kind
):
    raw = bytearray(valid_files[kind])
    for _ in range(data.draw(st.integers(0, 8), label="n_flips")):
        i = data.draw(st.integers(0, len(raw) - 1), label="offset")
        raw[i] = data.draw(st.integers(0, 255), label="byte")
    cut = data.draw(st.integers(1, len(raw)), label="cut")
    path = tmp_path / f"bytes_{kind}.npz"
    path.write_bytes(bytes(raw[:cut]))
    load_both(kind, path)


# Values a hostile or buggy writer might put into an array.
_VALUES = st.sampled_from([0.0, -1.0, 1.0, 1e-300, 1e6, -1e6, np.nan, np.inf, -np.inf, 0.5])
_JSON = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-3, 3)
    | st.floats(allow_nan=False)
    | st.text(max_size=4),
    lambda inner: (
        st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=4), inner, max_size=3)
    ),
    max_leaves=6,
)


@st.composite
def array_mutation(draw, value: np.ndarray) -> np.ndarray:
    """A changed version of ``value``: a poked entry, a new shape or rank, or a new dtype."""
    how = draw(st.sampled_from(["poke", "reshape", "resize", "scalar", "dtype", "empty"]))
    if how == "poke" and value.size:
        out = value.astype(float).copy()
        out.flat[draw(st.integers(0, value.size - 1))] = draw(_VALUES)
        return out
    if how == "reshape" and value.size:
        return value.reshape(-1) if value.ndim > 1 else value.reshape(1, -1)
    if how == "resize":
        shape = tuple(draw(st.lists(st.integers(0, 4), min_size=0, max_size=4)))
        return np.full(shape, draw(_VALUES))
    if how == "scalar":
        return np.array(draw(_VALUES))
    if how == "dtype":
        dtype = draw(st.sampled_from([np.int8, np.uint8, np.int64, np.bool_, np.float32]))
        with np.errstate(all="ignore"):
            return np.nan_to_num(value.astype(float)).astype(dtype)
    return np.zeros((0,) * max(value.ndim, 1))


@FUZZ
@given(data=st.data(), kind=st.sampled_from(KINDS))
def test_structural_mutations_load_or_raise_value_error(valid_files, tmp_path, data, kind):
    source = tmp_path / f"valid_{kind}.npz"
    source.write_bytes(valid_files[kind])
    arrays, meta = load_npz(source)
    for _ in range(data.draw(st.integers(1, 3), label="n_mutations")):
        target = data.draw(st.sampled_from(["array", "drop array", "meta", "drop meta"]))
        if target == "array":
            name = data.draw(st.sampled_from(sorted(arrays)), label="array")
            arrays[name] = data.draw(array_mutation(arrays[name]), label="new value")
        elif target == "drop array" and arrays:
            arrays.pop(data.draw(st.sampled_from(sorted(arrays)), label="dropped"))
        elif target == "meta":
            key = data.draw(st.sampled_from(sorted(meta)), label="key")
            meta[key] = data.draw(_JSON, label="new meta")
        elif len(meta) > 3:
            meta.pop(data.draw(st.sampled_from(sorted(set(meta) - {"format"})), label="gone"))
    path = tmp_path / f"struct_{kind}.npz"
    header = dict(meta)
    kind_written = header.pop("kind", kind)
    version = header.pop("version", 1)
    header.pop("format", None)
    # save_npz puts kind and version in the header itself; odd values go through **meta.
    save_npz(path, "x", 1, arrays, {"kind": kind_written, "version": version, **header})
    load_both(kind, path)


class _Payload:
    """Unpickling this would call ``_exploded``: the test fails if that ever happens."""

    def __reduce__(self):
        return (_exploded, ())


def _exploded():  # pragma: no cover - must never run
    raise AssertionError("code from a model file was executed")


@pytest.mark.parametrize("kind", KINDS)
def test_hostile_pickled_array_is_refused_without_running_it(tmp_path, kind, monkeypatch):
    path = tmp_path / f"hostile_{kind}.npz"
    meta = json.dumps({"format": "compliant", "kind": kind, "version": 1})
    payload = np.empty(1, dtype=object)
    payload[0] = _Payload()
    monkeypatch.undo()  # writing the hostile file needs pickle; loading it must not
    np.savez(path, priors=payload, __meta__=np.array(meta))
    monkeypatch.setattr(pickle, "load", _no_pickle)
    monkeypatch.setattr(pickle, "loads", _no_pickle)
    for loader in (CLASSES[kind].load, load_model):
        with pytest.raises(ValueError, match=r"not a readable \.npz"):
            loader(path)


@pytest.mark.parametrize("kind", KINDS)
def test_newer_version_and_other_kind_are_refused(valid_files, tmp_path, kind):
    source = tmp_path / "valid.npz"
    source.write_bytes(valid_files[kind])
    arrays, meta = load_npz(source)
    extra = {k: v for k, v in meta.items() if k not in ("format", "kind", "version")}
    newer = tmp_path / "newer.npz"
    save_npz(newer, kind, 99, arrays, extra)
    with pytest.raises(ValueError, match="format version 99"):
        CLASSES[kind].load(newer)
    with pytest.raises(ValueError, match="format version 99"):
        load_model(newer)
    other = next(k for k in KINDS if k != kind)
    with pytest.raises(ValueError, match=f"expected a '{other}'"):
        CLASSES[other].load(source)


def test_unknown_kind_is_refused_by_load_model(tmp_path):
    path = tmp_path / "odd.npz"
    save_npz(path, "Robot", 1, {"priors": np.ones(1)})
    with pytest.raises(ValueError, match="holds a 'Robot'"):
        load_model(path)
