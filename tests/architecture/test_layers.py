"""The layer rules hold for the project (tests/architecture/import_graph.py), and the check fails on
each kind of violation planted in a small tree of its own."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.architecture.import_graph import import_graph, longest_chain, violations

ROOT = Path(__file__).resolve().parents[2]


def test_the_project_keeps_its_layers():
    assert violations(ROOT) == []


def _tree(tmp_path: Path, files: dict[str, str]) -> Path:
    base = {"core/__init__.py": "", "core/a/__init__.py": "", "core/a/x.py": "", "core/b/__init__.py": "",
            "core/b/y.py": "", "storage/__init__.py": "", "storage/s.py": "", "workers/__init__.py": "",
            "workers/w.py": "", "api/__init__.py": "", "api/r.py": ""}
    for rel, text in {**base, **files}.items():
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text(text)
    return tmp_path


def test_a_clean_tree_passes(tmp_path):
    root = _tree(tmp_path, {"api/r.py": "from workers import w\n", "workers/w.py": "import storage.s\n",
                            "storage/s.py": "from core.a.x import thing\n", "core/b/y.py": "from core.a import x\n"})
    assert violations(root) == []
    assert longest_chain(import_graph(root)) == ["api.r", "workers.w", "storage.s", "core.a.x"]


@pytest.mark.parametrize("files, expected", [
    ({"core/a/x.py": "def f():\n    from storage.s import thing\n"}, "upward: core.a.x -> storage.s"),
    ({"storage/s.py": "import workers.w\n"}, "upward: storage.s -> workers.w"),
    ({"workers/w.py": "from api import r\n"}, "upward: workers.w -> api"),
    ({"storage/s.py": "from storage import t\n", "storage/t.py": "from storage.s import v\n"},
     "file cycle: storage.s <-> storage.t"),
    ({"api/d/__init__.py": "from api.d import p\n", "api/d/p.py": "from api.d import q\n", "api/d/q.py": ""},
     "file cycle: api.d <-> api.d.p"),
    ({"core/a/x.py": "from core.b import y\n", "core/b/y.py": "from core.a.x import f\n"},
     "file cycle: core.a.x <-> core.b.y"),
    ({"core/a/x.py": "from core.b.y import f\n", "core/b/z.py": "from core.a.w import g\n", "core/a/w.py": ""},
     "core subpackage cycle: a <-> b"),
])
def test_each_planted_violation_is_reported(tmp_path, files, expected):
    assert expected in violations(_tree(tmp_path, files))
