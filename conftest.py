"""Test-suite settings shared by tests/ and plugins/.

Access checks are on in every World the tests build (also in CLI subprocesses, which inherit
the environment): a system that touches a column or a resource it does not declare raises
``airspace.ecs.world.UndeclaredAccess``.

The cold-start helper (``airspace._precompile``) is off: a test's ``airspace run`` on a cold
cache would otherwise leave a second process compiling beside the suite; its own tests switch
it on where they use it.
"""

import os

os.environ.setdefault("AIRSPACE_CHECK_ACCESS", "1")
os.environ.setdefault("AIRSPACE_PRECOMPILE", "0")
