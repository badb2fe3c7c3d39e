"""Package layout: the top-level folders are the layers, imported as ``motiond.<layer>``.

``import daemon`` would collide with python-daemon and a user's ``drivers.py`` would shadow
ours, so each folder is mapped under the ``motiond`` namespace.  Sub-packages are found
automatically, so a new sub-folder with an ``__init__.py`` needs no edit here.
"""

from setuptools import find_packages, setup

LAYERS = ("daemon", "controllers", "drivers", "sim_backend", "configs")

packages: list[str] = []
package_dir: dict[str, str] = {}
for layer in LAYERS:
    package_dir[f"motiond.{layer}"] = layer
    packages.append(f"motiond.{layer}")
    packages.extend(f"motiond.{layer}.{sub}" for sub in find_packages(layer))

setup(packages=packages, package_dir=package_dir)
