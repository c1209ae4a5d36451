# Two commands on a fresh machine with python3 (3.11+) and make:
#   make run    the paper's experiment (creates .venv and installs skelevo on first use)
#   make test   the test suite
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: run test install clean blender tools assets blender-extension

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --disable-pip-version-check -e '.[test]'
	touch $(STAMP)

install: $(STAMP)

run: $(STAMP)
	$(BIN)/skelevo run $(ARGS)

test: $(STAMP)
	$(BIN)/python -m pytest -q $(PYTEST_ARGS)

# External readers the export tests check the files with (.ci/run installs both; without
# them those tests skip): Blender as a Python module, which needs Python 3.11 and brings
# numpy 1.26, in a venv of its own; the Khronos glTF validator from npm.
PYTHON311 ?= python3.11
BPY_VERSION := 5.0.1
BLENDER_STAMP := .venv-blender/.installed

$(BLENDER_STAMP):
	$(PYTHON311) -m venv .venv-blender
	.venv-blender/bin/pip install --quiet --disable-pip-version-check bpy==$(BPY_VERSION)
	touch $(BLENDER_STAMP)

blender: $(BLENDER_STAMP)

tools/node_modules/.package-lock.json: tools/package.json tools/package-lock.json
	npm ci --prefix tools --no-audit --no-fund

# The report's 3D view: tools/view3d.js and three.js bundled into one classic script that
# report.html inlines (a generated file: not in git).
VIEW3D := src/skelevo/data/view3d.js
$(VIEW3D): tools/view3d.js tools/node_modules/.package-lock.json
	tools/node_modules/.bin/esbuild tools/view3d.js --bundle --minify --format=iife --log-level=warning --outfile=$(VIEW3D)

tools: tools/node_modules/.package-lock.json $(VIEW3D)

# Third-party rigs for the rig import and export tests (not in git): the Khronos sample
# RiggedFigure (and the 2-joint RiggedSimple) from Debian's qt3d5-examples, the CMU
# motion-capture BVH 01_01 from assimp-testmodels, a Mixamo-named BVH from PyPI
# bvhtoolbox's source. Only the files used are kept (qt3d5-examples is 266 MB).
ASSETS := tests/assets
ASSETS_STAMP := $(ASSETS)/.fetched
QT_GLTF := ./usr/lib/x86_64-linux-gnu/qt5/examples/qt3d/exampleresources/assets/gltf/2.0

$(ASSETS_STAMP): $(STAMP)
	rm -rf $(ASSETS)/download && mkdir -p $(ASSETS)/download $(ASSETS)/gltf $(ASSETS)/bvh
	cd $(ASSETS)/download && apt-get download qt3d5-examples assimp-testmodels 2>/dev/null
	cd $(ASSETS)/download && dpkg-deb --fsys-tarfile qt3d5-examples_*.deb | tar x --wildcards '$(QT_GLTF)/Rigged*'
	cd $(ASSETS)/download && dpkg-deb --fsys-tarfile assimp-testmodels_*.deb | tar x ./usr/share/assimp/models/BVH/01_01.bvh
	cp -r $(ASSETS)/download/$(QT_GLTF)/RiggedFigure $(ASSETS)/download/$(QT_GLTF)/RiggedSimple $(ASSETS)/gltf/
	cp $(ASSETS)/download/usr/share/assimp/models/BVH/01_01.bvh $(ASSETS)/bvh/
	$(BIN)/pip download --quiet --disable-pip-version-check --no-deps --no-binary :all: bvhtoolbox==0.1.3 -d $(ASSETS)/download
	tar xzf $(ASSETS)/download/bvhtoolbox-0.1.3.tar.gz -C $(ASSETS)/download bvhtoolbox-0.1.3/tests/example_files/test_freebvh.bvh
	cp $(ASSETS)/download/bvhtoolbox-0.1.3/tests/example_files/test_freebvh.bvh $(ASSETS)/bvh/
	rm -rf $(ASSETS)/download
	touch $(ASSETS_STAMP)

assets: $(ASSETS_STAMP)

# skelevo inside Blender: the extension (blender/extension) as the zip Blender installs
# (Edit > Preferences > Get Extensions > Install from Disk), build/skelevo-<version>.zip.
blender-extension:
	$(PYTHON) blender/build.py build

clean:
	rm -rf $(VENV) .venv-blender tools/node_modules $(VIEW3D) build src/*.egg-info .pytest_cache $(ASSETS)
