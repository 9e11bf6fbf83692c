"""The import direction data -> models -> control -> outcome -> systems -> cli holds, so each layer is usable
alone."""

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
