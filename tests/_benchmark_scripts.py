"""The scripts under benchmarks/ loaded as modules, for the tests of their parts."""
import importlib.util
from pathlib import Path


def load_benchmark(name):
    """``benchmarks/<name>.py`` as a fresh module (not imported under its own name, so two
    tests may load it independently)."""
    path = Path(__file__).resolve().parent.parent / "benchmarks" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(f"{name}_benchmark", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
