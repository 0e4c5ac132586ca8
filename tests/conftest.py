from pathlib import Path

_CANDIDATE = Path(__file__).resolve().parents[1].parent / "shared" / "datasets" / "barn" / "barn_0-149.json"
#: the BARN worlds beside the project, or None where ../shared is absent (tests then skip)
BARN_FILE = _CANDIDATE if _CANDIDATE.exists() else None
