"""Package layout: the top-level folders are the layers, imported as ``motiond.<layer>``.

``import daemon`` would collide with python-daemon and a user's ``drivers.py`` would shadow
ours, so each folder is mapped under the ``motiond`` namespace.  Sub-packages are found
automatically, so a new sub-folder with an ``__init__.py`` needs no edit here.
"""

from setuptools import find_namespace_packages, find_packages, setup

LAYERS = ("daemon", "controllers", "drivers", "sim_backend", "configs")

packages: list[str] = []
package_dir: dict[str, str] = {}
for layer in LAYERS:
    package_dir[f"motiond.{layer}"] = layer
    packages.append(f"motiond.{layer}")
    packages.extend(f"motiond.{layer}.{sub}" for sub in find_packages(layer))
# The dashboard's vendored libraries are folders of data (JavaScript, licences), not Python:
# named as namespace packages so setuptools ships them as data without warning that it would
# ignore them (their files are listed by package-data in pyproject.toml).
DASHBOARD = "daemon/dashboard"
packages.extend(
    f"motiond.daemon.dashboard.{sub}"
    for sub in find_namespace_packages(DASHBOARD, exclude=["*__pycache__*"])
    if all(part.isidentifier() for part in sub.split("."))  # what Python could import
)

setup(packages=packages, package_dir=package_dir)
