import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# evorobotpy's published results on the double pole, bundled with the package (see its README.md).
REFERENCE_DIR = ROOT / "src" / "evoseed" / "data" / "evorobotpy"
CONFIG = ROOT / "configs" / "ErDpole.ini"
sys.path.insert(0, str(Path(__file__).parent))
