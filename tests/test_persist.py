"""The bundle format: a zip of meta.json and arrays.npz, read back without pickle."""

from __future__ import annotations

import io
import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

from quadfdd import __version__
from quadfdd.core.bundle_format import FORMAT_VERSION
from quadfdd.core.errors import QuadfddError
from quadfdd.core.persist import load_bundle, nest, save_bundle, unnest


def write_zip(path, members: dict[str, bytes]):
    with zipfile.ZipFile(path, "w") as zf:
        for name, content in members.items():
            zf.writestr(name, content)
    return path


def npz_bytes(**arrays) -> bytes:
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    return buffer.getvalue()


def meta_bytes(**overrides) -> bytes:
    meta = {"format": "quadfdd-bundle", "format_version": 1, "kind": "thing",
            "quadfdd_version": "0.0"}
    return json.dumps({**meta, **overrides}).encode()


def test_round_trip_keeps_meta_arrays_nesting_and_strings(tmp_path):
    arrays = {"stage1/components": np.arange(6.0).reshape(2, 3), "stage1/n": np.int64(3),
              "names": ["psi", "θ", "V1"], "flags": np.array([True, False])}
    meta = {"alpha": np.float64(0.99), "groups": {"angles": ["psi"]}, "n": np.int32(4),
            "vector": np.array([1.0, 2.0])}
    path = save_bundle(tmp_path / "b.qfdd", "thing", meta, arrays)
    assert path == tmp_path / "b.qfdd"
    loaded_meta, loaded = load_bundle(path, "thing")
    assert loaded_meta == {"format": "quadfdd-bundle", "format_version": FORMAT_VERSION,
                           "kind": "thing", "kind_version": 1, "quadfdd_version": __version__, "alpha": 0.99,
                           "groups": {"angles": ["psi"]}, "n": 4, "vector": [1.0, 2.0]}
    assert set(loaded) == set(arrays)
    np.testing.assert_array_equal(loaded["stage1/components"], arrays["stage1/components"])
    assert loaded["names"].dtype.kind == "U" and list(loaded["names"]) == ["psi", "θ", "V1"]
    assert loaded["flags"].dtype == bool
    assert unnest("stage1", {"stage1": {}}, loaded)[1].keys() == {"components", "n"}
    # the members are plain files that other tools can read
    with zipfile.ZipFile(path) as zf:
        assert sorted(zf.namelist()) == ["arrays.npz", "meta.json"]
        assert json.loads(zf.read("meta.json"))["kind"] == "thing"


def test_nest_and_unnest_are_inverse():
    coarse = ({"n": 2, "sub": {"x": 1}}, {"a": np.zeros(2), "b/c": np.ones(1)})
    fine = ({"k": "v"}, {"a": np.ones(3)})
    meta, arrays = nest({"own": 1}, {"own": np.zeros(1)}, {"coarse": coarse, "stages/fine": fine})
    assert meta == {"own": 1, "coarse": {"n": 2, "sub": {"x": 1}}, "stages": {"fine": {"k": "v"}}}
    assert set(arrays) == {"own", "coarse/a", "coarse/b/c", "stages/fine/a"}
    back = unnest("coarse", meta, arrays)
    assert back[0] == coarse[0] and back[1].keys() == coarse[1].keys()
    assert unnest("stages/fine", meta, arrays)[0] == fine[0]
    np.testing.assert_array_equal(unnest("stages/fine", meta, arrays)[1]["a"], fine[1]["a"])
    with pytest.raises(QuadfddError, match="holds no coar part"):
        unnest("coar", meta, arrays)  # a prefix is whole names, not the start of one
    with pytest.raises(QuadfddError, match="holds no stages/coarse part"):
        unnest("stages/coarse", meta, arrays)
    with pytest.raises(QuadfddError, match="two parts"):
        nest(meta, arrays, {"coarse": fine})
    with pytest.raises(QuadfddError, match="names joined by"):
        nest({}, {}, {"a//b": fine})


def test_object_arrays_and_reserved_keys_are_refused(tmp_path):
    with pytest.raises(QuadfddError, match="dtype object"):
        save_bundle(tmp_path / "x", "thing", {}, {"bad": np.array([{"a": 1}], dtype=object)})
    strings = save_bundle(tmp_path / "s", "thing", {}, {"s": np.array(["a", "bc"], dtype=object)})
    assert load_bundle(strings, "thing")[1]["s"].dtype.kind == "U"
    with pytest.raises(QuadfddError, match="reserved keys"):
        save_bundle(tmp_path / "x", "thing", {"kind": "other"}, {})
    with pytest.raises(QuadfddError, match="not JSON-serialisable"):
        save_bundle(tmp_path / "x", "thing", {"f": object()}, {})
    with pytest.raises(QuadfddError, match="not JSON-serialisable"):
        save_bundle(tmp_path / "x", "thing", {"f": float("nan")}, {})
    with pytest.raises(QuadfddError, match="does not exist"):
        save_bundle(tmp_path / "no" / "x", "thing", {}, {})
    assert not list(tmp_path.glob(".*tmp*"))


def test_missing_and_non_zip_files_are_refused(tmp_path):
    with pytest.raises(QuadfddError, match="does not exist"):
        load_bundle(tmp_path / "absent.qfdd", "thing")
    text = tmp_path / "notes.txt"
    text.write_text("hello")
    with pytest.raises(QuadfddError, match="not a zip file"):
        load_bundle(text, "thing")


def test_corrupt_zip_is_refused(tmp_path):
    path = save_bundle(tmp_path / "b.qfdd", "thing", {}, {"a": np.arange(1000.0)})
    raw = bytearray(path.read_bytes())
    start = raw.find(b"arrays.npz") + 40  # inside the compressed arrays member
    raw[start:start + 20] = bytes(20)
    path.write_bytes(bytes(raw))
    with pytest.raises(QuadfddError, match="corrupt"):
        load_bundle(path, "thing")


@pytest.mark.parametrize("members, message", [
    ({"meta.json": meta_bytes()}, "lacks arrays.npz"),
    ({"arrays.npz": npz_bytes()}, "lacks meta.json"),
    ({"meta.json": b"{not json", "arrays.npz": npz_bytes()}, "corrupt"),
    ({"meta.json": meta_bytes(format="other"), "arrays.npz": npz_bytes()}, "not a quadfdd bundle"),
    ({"meta.json": b"[1, 2]", "arrays.npz": npz_bytes()}, "not a quadfdd bundle"),
    ({"meta.json": meta_bytes(kind="hybrid-model"), "arrays.npz": npz_bytes()},
     "holds a 'hybrid-model', not a 'thing'"),
    ({"meta.json": meta_bytes(format_version=FORMAT_VERSION + 1), "arrays.npz": npz_bytes()},
     "upgrade quadfdd"),
    ({"meta.json": meta_bytes(format_version="1"), "arrays.npz": npz_bytes()}, "unknown bundle format"),
    ({"meta.json": meta_bytes(), "arrays.npz": b"garbage"}, "corrupt"),
])
def test_wrong_content_is_refused_with_a_clear_message(tmp_path, members, message):
    path = write_zip(tmp_path / "b.qfdd", members)
    with pytest.raises(QuadfddError, match=message):
        load_bundle(path, "thing")


def test_pickled_arrays_are_never_loaded(tmp_path):
    pickled = npz_bytes(obj=np.array([{"payload": 1}], dtype=object))
    path = write_zip(tmp_path / "b.qfdd", {"meta.json": meta_bytes(), "arrays.npz": pickled})
    with pytest.raises(QuadfddError, match="corrupt or unreadable"):
        load_bundle(path, "thing")


def bundle_conventions(root: Path) -> list[str]:
    """Where a class of the source breaks the one persistence convention: ``to_bundle()`` paired with the
    classmethod ``from_bundle(meta, arrays)``, no second family (``restore``, ``from_dict``, ``to_arrays``)."""
    import ast

    found = []
    for path in sorted((root / "src").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if not isinstance(node, ast.ClassDef):
                continue
            methods = {f.name: f for f in node.body if isinstance(f, ast.FunctionDef)}
            where = f"{path.relative_to(root)}: {node.name}"
            found += [f"{where}.{name}" for name in ("restore", "to_arrays", "from_arrays") if name in methods]
            if "from_dict" in methods and "to_bundle" in methods:
                found.append(f"{where} has both from_dict and to_bundle")
            if "to_bundle" in methods:
                load = methods.get("from_bundle")
                args = [] if load is None else [a.arg for a in load.args.args]
                if (load is None or args[:3] != ["cls", "meta", "arrays"] or len(args) - 3 > len(load.args.defaults)
                        or not any(getattr(d, "id", None) == "classmethod" for d in load.decorator_list)):
                    found.append(f"{where}: to_bundle without the classmethod from_bundle(meta, arrays)")
    return found


def test_every_saved_part_follows_one_convention(tmp_path):
    root = Path(__file__).resolve().parents[1]
    assert bundle_conventions(root) == []
    (tmp_path / "src").mkdir()
    (tmp_path / "src" / "m.py").write_text(
        "class A:\n    def to_bundle(self): ...\n    def restore(self, meta, arrays): ...\n"
        "class B:\n    def to_bundle(self): ...\n    @classmethod\n    def from_bundle(cls, airframe, meta, arrays): ...\n"
        "class C:\n    def to_bundle(self): ...\n    @classmethod\n    def from_bundle(cls, meta, arrays, path='x'): ...\n")
    assert bundle_conventions(tmp_path) == ["src/m.py: A.restore",
                                            "src/m.py: A: to_bundle without the classmethod from_bundle(meta, arrays)",
                                            "src/m.py: B: to_bundle without the classmethod from_bundle(meta, arrays)"]
