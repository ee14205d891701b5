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


def _imports(path: Path) -> set[str]:
    """Absolute names of every module ``path`` imports (relative imports resolved), lazy ones too."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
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


def _layer_of(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[0] == "ewf_env" and parts[1] in LAYERS else None


@pytest.mark.parametrize("layer", LAYERS)
def test_layers_import_only_earlier_layers(layer):
    allowed = set(LAYERS[: LAYERS.index(layer) + 1])
    bad = {}
    for path in _modules(layer):
        above = {m for m in _imports(path) if _layer_of(m) not in (None, *allowed)}
        if above:
            bad[str(path.relative_to(ROOT))] = sorted(above)
    assert not bad, f"{layer} imports layers above it: {bad}"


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


@pytest.mark.parametrize(
    "old, name",
    [("ewf_env.sb3", n) for n in ("AgentVecEnv", "FormationEnvFactory", "SuiteFieldSampler", "ActionRepeat")]
    + [("ewf_env.paper", "run_paper"), ("ewf_env.readings", "main"), ("ewf_env.suite", "suite_scenario")],
)
def test_old_module_paths_still_import(old, name):
    import importlib

    assert getattr(importlib.import_module(old), name) is not None


def test_moved_modules_are_the_new_modules():
    import importlib

    from ewf_env import MOVED_MODULES

    assert {"ewf_env.scenario", "ewf_env.outcome", "ewf_env.observation", "ewf_env.rewards"} <= set(MOVED_MODULES)
    for old, new in MOVED_MODULES.items():
        module = importlib.import_module(old)
        assert module is importlib.import_module(new) and module.__spec__.name == new
    from ewf_env.formation_env import EWFFormationEnv  # noqa: F401  (a from-import of an old path)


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
    assert set(scripts) == {"ewf-paper", "ewf-readings", "ewf-suite", "ewf-evaluate"}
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
