"""The package's architecture and public surface: layering by imports, the documented names and
commands, the ids registered on import."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PKG = ROOT / "ewf_env"
LAYERS = ("guidance", "core", "suite", "analysis", "training")  # each may import only those before it


def _imports(path: Path, source: str | None = None) -> set[str]:
    """Absolute names of every module ``path`` imports (relative imports resolved), lazy ones too."""
    tree = ast.parse(path.read_text(encoding="utf-8") if source is None else source)
    package = ".".join(path.relative_to(ROOT).with_suffix("").parts[:-1])
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            out.add(mod)
            out.update(f"{mod}.{a.name}" for a in node.names)
    return out


def _modules(sub: str) -> list[Path]:
    return sorted((PKG / sub).rglob("*.py"))


# The whole tree, lowest first: each part may import only the parts at or below it. ewf_env's root
# (__init__, paper.py, readings.py) sits on its layers; baselines on ewf_env; the scripts on top.
RANKS = (*(f"ewf_env.{layer}" for layer in LAYERS), "ewf_env", "baselines", "scripts")
SCRIPT_DIRS = ("benchmarks", "scripts", "examples")


def _rank_of_module(name: str) -> int | None:
    """The rank of an imported module of this project; None for the standard library, third parties
    and package data (``ewf_env.assets``)."""
    parts = name.split(".")
    if parts[0] == "ewf_env":
        if len(parts) > 1 and parts[1] == "assets":
            return None
        return LAYERS.index(parts[1]) if len(parts) > 1 and parts[1] in LAYERS else RANKS.index("ewf_env")
    if parts[0] == "baselines":
        return RANKS.index("baselines")
    if parts[0] in ("train", *SCRIPT_DIRS):
        return RANKS.index("scripts")
    return None


def _rank_of_file(path: Path) -> int:
    parts = path.relative_to(ROOT).parts
    if parts[0] == "ewf_env":
        return LAYERS.index(parts[1]) if parts[1] in LAYERS else RANKS.index("ewf_env")
    return RANKS.index("baselines") if parts[0] == "baselines" else RANKS.index("scripts")


def _upward(path: Path, source: str | None = None) -> list[str]:
    """The imports of ``path`` (or of ``source`` read as that file) that reach above its rank."""
    rank = _rank_of_file(path)
    return sorted(m for m in _imports(path, source) if (r := _rank_of_module(m)) is not None and r > rank)


def _tree() -> list[Path]:
    files = sorted(PKG.rglob("*.py")) + sorted((ROOT / "baselines").glob("*.py")) + [ROOT / "train.py"]
    return files + [p for d in SCRIPT_DIRS for p in sorted((ROOT / d).glob("*.py"))]


def test_every_file_imports_only_what_lies_below_it():
    bad = {str(p.relative_to(ROOT)): up for p in _tree() if (up := _upward(p))}
    assert not bad, f"imports of a higher part: {bad}"
    covered = {p.relative_to(ROOT).parts[0] for p in _tree()}
    assert covered >= {"ewf_env", "baselines", "train.py", "benchmarks", "scripts", "examples"}


@pytest.mark.parametrize(
    "injected",
    ["import baselines", "from ewf_env import parallel_env", "import ewf_env", "from .. import core",
     "from ewf_env.core.batch import FieldBatch", "import train"],
)  # fmt: skip
def test_the_layer_check_fails_on_an_injected_upward_import(injected):
    path = PKG / "guidance" / "ewf.py"
    source = path.read_text(encoding="utf-8") + f"\n\ndef _late():\n    {injected}\n"
    assert _upward(path) == [] and _upward(path, source) != []


def test_the_package_never_imports_baselines():
    bad = [str(p.relative_to(ROOT)) for p in sorted(PKG.rglob("*.py")) if any(m.split(".")[0] == "baselines"
                                                                           for m in _imports(p))]  # fmt: skip
    assert not bad


@pytest.mark.parametrize("layer", LAYERS)
def test_layers_import_only_earlier_layers(layer):
    bad = {str(p.relative_to(ROOT)): up for p in _modules(layer) if (up := _upward(p))}
    assert not bad, f"{layer} imports layers above it: {bad}"


def test_the_guidance_law_loads_no_env_library_even_when_installed():
    code = (
        "import sys, ewf_env.guidance\n"
        "loaded = sorted(m for m in ('gymnasium', 'pettingzoo', 'pybullet') if m in sys.modules)\n"
        "assert not loaded, loaded\n"
        "import gymnasium, ewf_env\n"  # the ids are still registered once Gymnasium is imported
        "assert 'ewf/SingleUAV-v0' in gymnasium.registry and 'ewf/UAVSlots-v0' in gymnasium.registry\n"
        "print('ok')"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr


def test_only_the_world_imports_pybullet():
    users = [
        str(p.relative_to(ROOT))
        for p in sorted(PKG.rglob("*.py"))
        if any(m.split(".")[0] == "pybullet" or m.startswith("pybullet_utils") for m in _imports(p))
    ]
    assert users == ["ewf_env/core/world.py"]


def test_guidance_core_and_suite_never_import_training_libraries():
    heavy = {"stable_baselines3", "torch", "ray", "torchrl", "tensordict"}
    bad = {
        str(p.relative_to(ROOT)): sorted(m for m in _imports(p) if m.split(".")[0] in heavy)
        for layer in ("guidance", "core", "suite")
        for p in _modules(layer)
    }
    assert not {k: v for k, v in bad.items() if v}


def test_guidance_and_suite_import_with_numpy_alone():
    # a fresh interpreter in which every heavy dependency fails to import
    code = """
import sys
class Block:
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] in {'pettingzoo', 'gymnasium', 'pybullet', 'pybullet_utils', 'torch',
                                  'stable_baselines3', 'matplotlib', 'scipy'}:
            raise ImportError('blocked: ' + name)
sys.meta_path.insert(0, Block())
import ewf_env.guidance as g
from ewf_env.suite import suite_scenario, is_solvable
from ewf_env.core.scenario import load_scenario
sc = load_scenario(suite_scenario('open', 3))
assert is_solvable(sc) and g.formation_offsets('v', 5, 12.0).shape == (5, 2)
assert 'pybullet' not in sys.modules and 'pettingzoo' not in sys.modules
print('ok')
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr


PUBLIC = [
    "EWFExpert",
    "EWFFormationEnv",
    "REWARD_TERMS",
    "Scenario",
    "ScenarioError",
    "SingleUAVEnv",
    "UAVSlotVectorEnv",
    "VectorFormationEnv",
    "env",
    "load_scenario",
    "parallel_env",
    "raw_env",
    "scenario_names",
    "uav_slot_env",
    "vector_env",
]


def test_public_surface():
    import ewf_env

    assert sorted(ewf_env.__all__) == sorted(PUBLIC)
    for name in PUBLIC:
        assert getattr(ewf_env, name) is not None
    from ewf_env import EWFExpert, ScenarioError, env, parallel_env, raw_env  # noqa: F401  (the README's)

    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        ewf_env.nope  # noqa: B018


@pytest.mark.parametrize("old, name", [("ewf_env.paper", "run_paper"), ("ewf_env.readings", "main")])
def test_python_m_entry_points_import(old, name):
    import importlib

    assert getattr(importlib.import_module(old), name) is not None


@pytest.mark.parametrize("old", ["ewf_env.scenario", "ewf_env.formation_env", "ewf_env.rollout", "ewf_env.sb3"])
def test_removed_module_paths_name_the_new_ones(old):
    import importlib

    from ewf_env import REMOVED_MODULES

    with pytest.raises(ImportError, match=rf"{old} was removed in ewf-env 0.4 .*import ewf_env\.") as err:
        importlib.import_module(old)
    assert REMOVED_MODULES[old] in str(err.value)
    with pytest.raises(ImportError, match="removed in ewf-env 0.4"):
        exec(f"from {old.rsplit('.', 1)[0]} import {old.rsplit('.', 1)[1]}")


def test_registered_ids():
    import gymnasium
    import numpy as np
    import pettingzoo

    import ewf_env  # noqa: F401  (registers)

    par = pettingzoo.make("parallel", "ewf/Formation-v1", scenario="paper")
    par.reset(seed=0)
    par.close()
    single = gymnasium.make("ewf/SingleUAV-v0", scenario="paper", max_cycles=5)
    obs, _ = single.reset(seed=0)
    assert obs.shape == single.observation_space.shape
    single.step(np.zeros(2, np.float32))
    single.close()


@pytest.mark.parametrize(
    "command",
    [
        ["-m", "ewf_env.paper", "--help"],
        ["-m", "ewf_env.readings", "--help"],
        ["-m", "ewf_env.suite", "--help"],
        ["-m", "baselines.evaluate", "--help"],
    ],
)
def test_documented_commands_run(command):
    out = subprocess.run([sys.executable, *command], capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 0 and "usage" in out.stdout.lower(), out.stderr


def test_console_scripts_point_at_mains():
    import importlib
    from importlib.metadata import entry_points

    scripts = {e.name: e for e in entry_points(group="console_scripts") if e.name.startswith("ewf-")}
    assert set(scripts) == {"ewf-paper", "ewf-readings", "ewf-suite", "ewf-evaluate", "ewf-train"}
    for e in scripts.values():
        module, func = e.value.split(":")
        assert callable(getattr(importlib.import_module(module), func))


def _code_lines(path: Path) -> int:
    """Lines holding code: not blank, not comments, not docstrings (a class docstring is the
    env's spec, and it should be complete, not short)."""
    import io
    import tokenize

    src = path.read_text(encoding="utf-8")
    doc: set[int] = set()
    for node in ast.walk(ast.parse(src)):
        body = getattr(node, "body", None)
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)) and body:
            first = body[0]
            value = getattr(first, "value", None)
            if isinstance(first, ast.Expr) and isinstance(value, ast.Constant) and isinstance(value.value, str):
                doc.update(range(first.lineno, first.end_lineno + 1))
    skip = {tokenize.COMMENT, tokenize.NL, tokenize.NEWLINE, tokenize.INDENT, tokenize.DEDENT, tokenize.ENDMARKER}
    code: set[int] = set()
    for tok in tokenize.generate_tokens(io.StringIO(src).readline):
        if tok.type not in skip:
            code.update(range(tok.start[0], tok.end[0] + 1))
    return len(code - doc)


def test_files_stay_small():
    # a newcomer reads a module in one sitting: at most ~400 lines of code (ruff's layout, one
    # argument a line where a call is long, included)
    files = sorted(list(PKG.rglob("*.py")) + list((ROOT / "baselines").glob("*.py")) + [ROOT / "train.py"])
    long = {str(p.relative_to(ROOT)): n for p in files if (n := _code_lines(p)) > 420}
    assert not long, long


def test_readme_snippet_runs_as_written():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    snippet = text.split("```python\n", 1)[1].split("```", 1)[0]
    out = subprocess.run([sys.executable, "-c", snippet], capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().endswith("True")  # the expert flown through absolute mode reached the goal


def test_readme_vector_env_snippet_runs_as_written():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    block = text.split("```python\n", 2)[2].split("```", 1)[0]
    snippet = "\n".join(line[2:] if line.startswith("  ") else line for line in block.splitlines())
    snippet += "\nassert obs.shape[:2] == (64, 10) and rewards.shape == (64,)\nprint('ok')"
    out = subprocess.run([sys.executable, "-c", snippet], capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert out.returncode == 0 and out.stdout.strip().endswith("ok"), out.stderr
