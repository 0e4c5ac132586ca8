from pathlib import Path

from hypothesis import settings

# Deterministic fuzzing: the same cases on every run and every machine (no example database).
settings.register_profile("ddmpc", derandomize=True, database=None)
settings.load_profile("ddmpc")

_CANDIDATE = Path(__file__).resolve().parents[1].parent / "shared" / "datasets" / "barn" / "barn_0-149.json"
#: the BARN worlds beside the project, or None where ../shared is absent (tests then skip)
BARN_FILE = _CANDIDATE if _CANDIDATE.exists() else None
EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
