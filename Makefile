# Two commands on a fresh machine:
#   make serve   — set up and serve the shipped model on http://127.0.0.1:8000
#   make test    — set up and run the linter and the whole test suite
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
PIP    := $(PY) -m pip
HOST   ?= 127.0.0.1
PORT   ?= 8000
VERSION ?= 0.0.0-dev

# glibc: serve the 30–50 MB buffers of a 30K-strand answer from the heap and keep them,
# instead of mapping and page-faulting them anew for every request (README, Settings)
serve bench: export MALLOC_MMAP_THRESHOLD_ = 268435456
serve bench: export MALLOC_TRIM_THRESHOLD_ = 1073741824

.PHONY: serve test setup setup-dev web validator browser lint pytest openapi data train \
        export view-head evaluate card montage bench podman-smoke scale-fault k8s-validate blender-addon \
        blender-check clean

# ------------------------------------------------------------------ environments
$(VENV)/.runtime: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PIP) install -q --upgrade pip
	$(PIP) install -q -e .
	touch $@

$(VENV)/.dev: pyproject.toml $(VENV)/.runtime
	$(PIP) install -q -e '.[train,dev]'
	touch $@

setup: $(VENV)/.runtime
setup-dev: $(VENV)/.dev

web/dist/index.html: web/package.json web/package-lock.json $(wildcard web/src/*) web/build.mjs
	npm --prefix web ci --no-audit --no-fund
	npm --prefix web run build

web: web/dist/index.html

validator: tools/gltf-validator/node_modules/.package-lock.json
tools/gltf-validator/node_modules/.package-lock.json: tools/gltf-validator/package-lock.json
	npm ci --prefix tools/gltf-validator --no-audit --no-fund

# headless Chromium for the page test (Debian's package; Playwright never downloads one)
browser:
	@command -v chromium >/dev/null || { apt-get update -qq && \
	    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null; }

# ------------------------------------------------------------------ the two commands
serve: setup web
	HAIRNET_HOST=$(HOST) HAIRNET_PORT=$(PORT) $(PY) -m service

test: setup-dev web validator browser lint pytest

lint:
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

pytest:
	$(PY) -m pytest

# ------------------------------------------------------------------ the pipeline
openapi: setup
	$(PY) -m service.openapi > openapi.yaml

data: setup-dev   # the fixed test splits (generator v2 clean and photo-made, v3, v4, v5) and the training set
	$(PY) -m training.synth --count 200 --views 4 --seed 20181008 --generator 2 --out data/test-v2
	$(PY) -m training.synth --count 200 --views 4 --seed 20181008 --generator 2 \
	    --photo-fraction 1 --out data/test-v2-photo
	$(PY) -m training.synth --count 200 --views 4 --seed 20181008 --generator 3 --out data/test-v3
	$(PY) -m training.synth --count 200 --views 4 --seed 20181008 --generator 4 --out data/test-v4
	$(PY) -m training.synth --count 200 --views 4 --seed 20181008 --generator 5 --out data/test-v5
	$(PY) -m training.synth --count 10000 --views 4 --seed $(SEED) --generator $(GENERATOR) \
	    --out $(TRAIN_DATA)

# the training set: 10,000 hairstyles of one seed and generator version. A chunk trains on
# fresh hairstyles once the network fits the last set's much better than unseen ones
# (docs/TRAINING.md), or when a new machine has to make a set anyway; data/train-v2 is seed 2
# of generator 2 (chunks 2–6), data/train-v2-s3 seed 3 (chunk 7, 1.6.0), data/train-v3-s4
# seed 4 of generator 3 (chunk 8, 1.7.0), data/train-v3-s5 seed 5 (chunk 9, 1.8.0),
# data/train-v4-s6 seed 6 of generator 4 (chunk 10, not shipped), data/train-v4-s7 seed 7
# (chunk 11, 1.9.0), seed 8 of generator 4 (chunk 12 half width, stopped; chunk 13, 1.10.0,
# the wide network's first, ~1.9 passes), seed 9 (chunk 14, 1.11.0, ~2.2 passes), seed 10
# (chunks 15–16, not shipped: no gain by step 1,000 at 5e-5, −0.09% at 2e-5); seed 12 of
# generator 5 (curls that take their length from the strand, docs/TRAINING.md: chunk 18,
# 1.12.0, ~1.1 passes; chunk 19, 1.13.0, a second pass); seed 13 (chunk 20, 1.14.0, ~1.2
# passes); seed 14 (chunk 21, 1.15.0, ~1.2 passes); seed 14 mixed with generator 4's seed 11
# and v5's seed 13 (chunk 22, MIX below, not shipped: v5's split worse in front); seed 15
# mixed with v5's 14 and 13 and v4's 11, a quarter each (chunk 23, 1.16.0, from chunk
# 22's candidate); seed 16 mixed with v5's 15 and 14 and v4's 11 (chunk 24, 1.17.0).
SEED ?= 16
GENERATOR ?= 5
TRAIN_DATA ?= data/train-v$(GENERATOR)-s$(SEED)
# the weights a chunk starts from: an exported model folder (its lineage goes on)
INIT ?= models/hairnet-v1

montage: setup-dev
	$(PY) -m training.synth montage --out docs/synth

# the network: configs/cpu-wide.json (the paper's channels at 128 px, 1.10.0 on: grown from
# the half-width 1.9.0 by training.widen), configs/cpu-half.json (models/hairnet-v1-half,
# with INIT=models/hairnet-v1-half); its run folder
CONFIG ?= configs/cpu-wide.json
RUN ?= runs/$(basename $(notdir $(CONFIG)))

train: setup-dev  # one chunk of training, from the shipped model's weights (docs/TRAINING.md)
	$(PY) -m training.train --config $(CONFIG) --init $(INIT) \
	    --data_dir $(TRAIN_DATA)$(if $(MIX),$(comma)$(MIX)) --out_dir $(RUN) \
	    --lr $(LR) --min_lr 1e-6 --ema_decay $(EMA) \
	    $(if $(MAX_HAIRSTYLES),--max_hairstyles $(MAX_HAIRSTYLES) --max_val_hairstyles \
	    $(shell echo $$(( $(MAX_HAIRSTYLES) / 19 )))) \
	    $(if $(MINUTES),--max_minutes $(MINUTES))  # MINUTES=60: the chunk's time budget
# more shard folders mixed into TRAIN_DATA's hairstyles (comma-separated), each capped with
# TRAIN_DATA at MAX_HAIRSTYLES training hairstyles (and a nineteenth of it for validation),
# so the mix fits in RAM: three sets of 3,167 take what one set of 9,500 does (~16 GB)
MIX ?=
MAX_HAIRSTYLES ?=
comma := ,
# a fine-tuning rate: chunks restarted at the config's 2e-4 did not beat 1.2.0; at 8e-5
# chunk 5's error rose for 1,500 steps before it fell, at 5e-5 chunk 6's average never did
LR ?= 5e-5
# the weights' moving average beside the raw ones; the better by validation is kept (0: off)
EMA ?= 0.999

export: setup-dev  # the shipped model is kept as runs/previous, the baseline of `make evaluate`
	rm -rf runs/previous && mkdir -p runs && cp -r models/hairnet-v1 runs/previous
	$(PY) -m training.export --checkpoint $(RUN)/ckpt-best.pt --out models/hairnet-v1 \
	    --calib-data $(TRAIN_DATA) --version $(VERSION)
	$(MAKE) view-head  # a new encoder needs its own view head

view-head: setup-dev  # the view head of models/hairnet-v1, on its encoder (about 10 min)
	$(PY) -m training.view_head models/hairnet-v1 $(TRAIN_DATA)

# the shipped model against runs/previous and the baselines, plain and mirror-averaged (the
# service's default answer: service/inference/mirror_average.py); test-v1 is generator v1's
# split, made from a worktree at e391328
EVALUATE = $(PY) -m training.evaluate --model models/hairnet-v1 --mirror-average \
    --train-data $(TRAIN_DATA) --ablation previous=runs/previous
evaluate: setup-dev
	$(EVALUATE) --data data/test-v2 --fit
	$(EVALUATE) --data data/test-v2-photo --out runs/eval/photo
	if [ -d data/test-v1 ]; then $(EVALUATE) --data data/test-v1 --out runs/eval/v1; fi
	if [ -d data/test-v3 ]; then $(EVALUATE) --data data/test-v3 --out runs/eval/v3; fi
	if [ -d data/test-v4 ]; then $(EVALUATE) --data data/test-v4 --out runs/eval/v4; fi
	if [ -d data/test-v5 ]; then $(EVALUATE) --data data/test-v5 --out runs/eval/v5; fi

card: setup-dev  # the model card from `make evaluate`'s folders; NOTES=file.md adds Notes
	$(PY) -m training.answer_montage models/hairnet-v1 $(ANSWERS_DATA) \
	    --out models/hairnet-v1/answers.png
	$(PY) -m training.model_card --model models/hairnet-v1 --eval runs/eval/hairnet-v1 \
	    --train-data $(TRAIN_DATA) --test-data data/test-v2 $(if $(NOTES),--notes $(NOTES)) \
	    --extra-eval "$(PHOTO_HEADING)=runs/eval/photo" \
	    $(if $(wildcard runs/eval/v1),--extra-eval "$(V1_HEADING)=runs/eval/v1") \
	    $(if $(wildcard runs/eval/v3),--extra-eval "$(V3_HEADING)=runs/eval/v3") \
	    $(if $(wildcard runs/eval/v4),--extra-eval "$(V4_HEADING)=runs/eval/v4") \
	    $(if $(wildcard runs/eval/v5),--extra-eval "$(V5_HEADING)=runs/eval/v5")
# the card's picture of answers beside the truth: the split that decides shipping
ANSWERS_DATA ?= data/test-v5
PHOTO_HEADING := Test inputs made the photo way (data/test-v2-photo: the same hairstyles and \
    views, directions from the service's estimator on shaded renders)
V1_HEADING := Generator v1's test split (data/test-v1, for continuity)
V3_HEADING := Generator v3's test split (data/test-v3: more long hair in front of the body)
V4_HEADING := Generator v4's test split (data/test-v4: front hair laid on the chest)
V5_HEADING := Generator v5's test split (data/test-v5: v4's hairstyles, curls that take \
    their length from the strand)

bench: setup-dev
	$(PY) -m bench.synth
	$(PY) -m bench.preprocess
	$(PY) -m bench.inference --checkpoint $(RUN)/ckpt-best.pt --model models/hairnet-v1
	$(PY) -m bench.e2e
	$(PY) -m bench.throughput

podman-smoke:
	bash .ci/podman-smoke.sh

scale-fault:   # 3 replicas behind nginx (compose `scale` profile), faults under load
	bash .ci/scale-fault.sh

k8s-validate:  # deploy/kubernetes against the Kubernetes schemas
	bash .ci/k8s-validate.sh

# the Blender add-on as an installable zip (README, "For artists"), and its CI check
blender-addon:
	mkdir -p build
	$(PYTHON) -c "import pathlib, zipfile; z = zipfile.ZipFile('build/hairnet_blender.zip', 'w'); \
	    [z.write(f, f.relative_to('tools/blender')) for f in \
	     sorted(pathlib.Path('tools/blender/hairnet_blender').glob('*.py'))]"
	@echo build/hairnet_blender.zip

blender-check:
	bash .ci/blender-check.sh

clean:
	rm -rf $(VENV) web/dist web/node_modules tools/gltf-validator/node_modules
