"""The import direction data -> models -> control -> outcome -> systems -> hardware -> sim -> cli holds, so
each layer is usable alone (the robot's controller needs nothing of the simulation)."""

import subprocess
import sys


def _loaded(code: str) -> str:
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return out.stdout.strip()


def test_pure_layers_load_neither_drake_nor_torch():
    code = (
        "import sys, gripmpc.data, gripmpc.control, gripmpc.outcome; "
        "print([m for m in ('pydrake', 'torch') if m in sys.modules])"
    )
    assert _loaded(code) == "[]"


def test_models_layer_does_not_load_drake():
    code = "import sys, gripmpc.models; print('pydrake' in sys.modules)"
    assert _loaded(code) == "False"


def test_cli_help_loads_neither_drake_nor_torch():
    code = (
        "import sys, contextlib, io\n"
        "from gripmpc.cli import main\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        "    try:\n        main(['--help'])\n    except SystemExit:\n        pass\n"
        "print([m for m in ('pydrake', 'torch') if m in sys.modules])"
    )
    assert _loaded(code) == "[]"


def _modules(package: str) -> list[str]:
    """Every module under ``package`` (found on disk, not imported)."""
    import importlib.util
    import pkgutil

    spec = importlib.util.find_spec(package)
    return [package] + [
        info.name for info in pkgutil.walk_packages(spec.submodule_search_locations, prefix=package + ".")
    ]


def test_robot_layers_never_import_the_simulation():
    """``gripmpc.systems`` (what runs on the robot) and ``gripmpc.hardware`` (the robot's process) import
    nothing of ``gripmpc.sim``: every one of their modules, imported, leaves no ``gripmpc.sim`` module
    loaded (the check must not pass merely because no module was imported: ``gripmpc.systems.controller``
    must be)."""
    modules = _modules("gripmpc.systems") + _modules("gripmpc.hardware")
    assert "gripmpc.systems.builders" in modules and "gripmpc.hardware.station" in modules
    code = (
        "import importlib, sys\n"
        f"for name in {modules!r}:\n"
        "    importlib.import_module(name)\n"
        "print(sorted(m for m in sys.modules if m == 'gripmpc.sim' or m.startswith('gripmpc.sim.')),"
        " 'gripmpc.systems.controller' in sys.modules)"
    )
    assert _loaded(code) == "[] True"
