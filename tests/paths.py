"""Where the tests find the repository's own files, whatever the working directory."""
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
MODELS = REPO / "models"
