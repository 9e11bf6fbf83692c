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


def test_the_models_layer_loads_torch_only_for_its_torch_side():
    """``gripmpc.models`` (the forecaster, the checkpoint loader, evaluation's figures) imports no torch;
    the network and the training loop bring it in on first use."""
    code = (
        "import sys, gripmpc.models; a = 'torch' in sys.modules; gripmpc.models.GripLSTM; "
        "print(a, 'torch' in sys.modules, gripmpc.models.train.__module__)"
    )
    assert _loaded(code) == "False True gripmpc.models.training"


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


def test_no_robot_module_imports_the_simulation_even_lazily():
    """No import statement anywhere in ``gripmpc/systems`` or ``gripmpc/hardware`` (a lazy one inside a
    function included) names ``gripmpc.sim``; the scan must see the lazy imports there are (the builders'
    ``make_release_policy``)."""
    import ast
    from pathlib import Path

    package = Path(__file__).resolve().parents[1] / "gripmpc"
    seen = set()
    for folder in ("systems", "hardware"):
        for path in sorted((package / folder).rglob("*.py")):
            for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
                if isinstance(node, ast.Import):
                    names = [a.name for a in node.names]
                elif isinstance(node, ast.ImportFrom):
                    names = [node.module or ""]
                else:
                    continue
                seen.update(names)
                assert not any(n == "gripmpc.sim" or n.startswith("gripmpc.sim.") for n in names), (
                    f"{path.relative_to(package)} imports {names}"
                )
    assert "gripmpc.systems.policies" in seen and "gripmpc.systems.builders" in seen


def test_the_controller_process_loads_no_taker(tmp_path):
    """``gripmpc hardware`` (a short run over ``memq://``, with a shipped scenario's controller part) runs
    the controller and leaves no module of the simulation loaded: no taker, no scene, no scenario. The check
    must not pass merely because nothing ran: the controller station must be loaded and metrics.json
    written."""
    code = (
        "import sys\n"
        "from gripmpc.cli import main\n"
        f"main(['hardware', '--lcm', 'memq://', '--duration', '0.05', '--out', {str(tmp_path)!r}, '--quiet',"
        " '--scenario', 'heavy_baton', '--set', 'controller.hold_grip=22'])\n"
        "print(sorted(m for m in sys.modules if m.startswith('gripmpc.sim.')),"
        " 'gripmpc.hardware.station' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip().splitlines()[-1] == "[] True", out.stderr[-2000:]
    assert (tmp_path / "metrics.json").is_file() and (tmp_path / "controller.yaml").is_file()
    assert "hold_grip: 22.0" in (tmp_path / "controller.yaml").read_text()


def test_the_shared_config_reader_loads_neither_drake_nor_torch():
    code = "import sys, gripmpc.config_yaml; print([m for m in ('pydrake', 'torch') if m in sys.modules])"
    assert _loaded(code) == "[]"
