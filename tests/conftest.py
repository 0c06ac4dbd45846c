"""The root of the test folders: its presence puts ``tests/`` on ``sys.path``.

pytest's default (prepend) import mode inserts the folder of a ``conftest.py`` that is not
in a package, so every test folder can import the shared helpers of :mod:`support`
(systems, the private FMU cache, the C leak-harness headers) whichever folder is run.
Nothing here is a fixture, except the plug-in distribution of :mod:`support.plugin`
(``plugin_site``, ``plugin_installed``), which tests of two folders install; each folder
opts into the rest in its own conftest.
"""

pytest_plugins = ["support.plugin"]
