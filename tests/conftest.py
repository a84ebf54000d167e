"""Test-session settings: a signing key of the session's own, so that no test reads or writes the user's."""

import os
import tempfile
from pathlib import Path

from chainedform._io import KEY_FILE

os.environ[KEY_FILE] = str(Path(tempfile.mkdtemp(prefix="chainedform-key-")) / "signing.key")
