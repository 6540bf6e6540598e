"""Test-suite settings shared by tests/ and plugins/.

Access checks are on in every World the tests build (also in CLI subprocesses, which inherit
the environment): a system that touches a column or a resource it does not declare raises
``airspace.ecs.world.UndeclaredAccess``.
"""

import os

os.environ.setdefault("AIRSPACE_CHECK_ACCESS", "1")
