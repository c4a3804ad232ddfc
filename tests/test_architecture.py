"""The package's import graph: no cycles, no upward imports from the low layers."""

from gphdm._devtools import imports


def test_no_import_cycles_and_no_upward_imports():
    assert imports.problems() == []


def test_the_checker_sees_a_cycle_and_an_upward_import():
    g = {"gphdm.a.x": {"gphdm.b.y"}, "gphdm.b.y": {"gphdm.a.x"}, "gphdm.kernels.k": {"gphdm.models.m"},
         "gphdm.models.m": set()}
    found = imports.problems(g)
    assert any("module cycle" in p and "gphdm.a.x" in p for p in found)
    assert any(p == "upward import: gphdm.kernels.k imports gphdm.models.m" for p in found)


def test_lazy_imports_count(tmp_path):
    f = tmp_path / "m.py"
    f.write_text("def f():\n    from gphdm.models import gphdm\n    import gphdm.kernels.stationary as s\n")
    assert imports.imports_of(f, {"gphdm.models", "gphdm.models.gphdm", "gphdm.kernels.stationary"}) == {
        "gphdm.models.gphdm", "gphdm.kernels.stationary"}
