# ccap as a Make pipeline: each stage re-runs exactly when one of its inputs changed, so an artist
# can edit an intermediate file (CENTERS.json, PINS.json) and run `make` again to redo only what
# follows.
#
#   make -f plugins/make/ccap.mk RIG=data/sample/rig.json OUT=out/sample [BIN=build/tools] [PINS=pins.json] [J=0]
#        [FLAGS=...] [LABEL_FLAGS=...] [PRETRACK_FLAGS=...] [SOLVE_FLAGS=...] [SNAP_FLAGS=...]
#
# Results: $(OUT)/snapped.json, $(OUT)/mattes/, $(OUT)/svg/, and the pictures in $(OUT)/overlay/<stage>/.
#
# What each stage depends on (plugins/README.md, "Make pipeline"):
#   label     RIG.json, every plate (from ccap-label --depfile), the label options
#   pretrack  SHOT.json, the pretrack options        solve  SHOT.json, CENTERS.json, PINS content, the solve options
#   snap      SOLVED.json, the snap options
# Options are recorded in $(OUT)/.ccap/<stage>.options, rewritten only when they change; PINS is
# copied to $(OUT)/.ccap/pins.json only when its content changes (a touch re-runs nothing). A stage
# whose per-frame outputs (fields, mattes, SVG, overlays) are missing runs again.

CCAP_MK_DIR := $(dir $(lastword $(MAKEFILE_LIST)))
RIG  ?= data/sample/rig.json
OUT  ?= out/sample
# Installed as PREFIX/share/ccap/plugins/make/ccap.mk: the tools are in PREFIX/bin.
BIN  ?= $(if $(wildcard $(CCAP_MK_DIR)../../../../bin/ccap-snap),$(CCAP_MK_DIR)../../../../bin,build/tools)
J    ?= 0
PINS ?=
FLAGS ?=
LABEL_FLAGS ?=
PRETRACK_FLAGS ?=
SOLVE_FLAGS ?=
SNAP_FLAGS ?=

STATE := $(OUT)/.ccap
# Threads change no result, so -j is not recorded.
THREADS := $(if $(filter -j --threads,$(FLAGS)),,-j $(J))

.PHONY: all label pretrack solve snap clean FORCE
all: snap
label: $(OUT)/shot.json
pretrack: $(OUT)/centers.json
solve: $(OUT)/solved.json
snap: $(OUT)/snapped.json
FORCE:

# The plates and the frame list (CCAP_FRAMES), as the last label run found them.
-include $(STATE)/label.d

# $(call ccap_missing,DIR/STEM,EXT): FORCE when a frame's DIR/STEM.FRAME.EXT is missing.
ccap_missing = $(if $(strip $(foreach f,$(CCAP_FRAMES),$(if $(wildcard $1.$f.$2),,$f))),FORCE)
# Writes TEXT into the target only when it differs from what the target holds.
ccap_record = @mkdir -p $(@D); printf '%s\n' '$(subst ','\'',$(strip $1))' > $@.tmp; \
  if cmp -s $@.tmp $@; then rm -f $@.tmp; else mv -f $@.tmp $@; fi

$(STATE)/label.options: FORCE
	$(call ccap_record,$(FLAGS) $(LABEL_FLAGS))
$(STATE)/pretrack.options: FORCE
	$(call ccap_record,$(FLAGS) $(PRETRACK_FLAGS))
$(STATE)/solve.options: FORCE
	$(call ccap_record,$(FLAGS) $(SOLVE_FLAGS) $(if $(PINS),--pins $(PINS)))
$(STATE)/snap.options: FORCE
	$(call ccap_record,$(FLAGS) $(SNAP_FLAGS))

# The pins' content: empty without PINS, so leaving PINS out after a pinned run re-solves without them.
$(STATE)/pins.json: FORCE
	@mkdir -p $(@D)
	@if [ -n '$(PINS)' ]; then \
	  if [ ! -f '$(PINS)' ]; then echo "ccap.mk: PINS=$(PINS): no such file" >&2; exit 2; fi; \
	  cmp -s '$(PINS)' $@ || cp '$(PINS)' $@; \
	elif [ ! -f $@ ] || [ -s $@ ]; then : > $@; fi

$(OUT)/shot.json: $(RIG) $(STATE)/label.options $(if $(wildcard $(OUT)/overlay/label/label.keys.png),,FORCE)
	@mkdir -p $(OUT)
	$(BIN)/ccap-label $(THREADS) $(FLAGS) $(LABEL_FLAGS) $(RIG) -o $@ --overlay $(OUT)/overlay/label --depfile $(STATE)/label.d

$(OUT)/centers.json: $(OUT)/shot.json $(STATE)/pretrack.options $(call ccap_missing,$(OUT)/fields/distance,exr)
	$(BIN)/ccap-pretrack $(THREADS) $(FLAGS) $(PRETRACK_FLAGS) $< -o $@ --fields $(OUT)/fields --overlay $(OUT)/overlay/pretrack

# With pins, the previous solve is the starting point (the paper's re-solve after an adjustment).
$(OUT)/solved.json: $(OUT)/shot.json $(OUT)/centers.json $(STATE)/pins.json $(STATE)/solve.options \
                    $(call ccap_missing,$(OUT)/overlay/solve/solve,png)
	$(BIN)/ccap-solve $(THREADS) $(FLAGS) $(SOLVE_FLAGS) $(OUT)/shot.json --centers $(OUT)/centers.json --fields $(OUT)/fields -o $@ \
	  $(if $(PINS),--pins $(PINS)) $(if $(and $(PINS),$(wildcard $@)),--init $@) --overlay $(OUT)/overlay/solve

$(OUT)/snapped.json: $(OUT)/solved.json $(STATE)/snap.options $(call ccap_missing,$(OUT)/mattes/matte,exr) \
                     $(call ccap_missing,$(OUT)/svg/snapped,svg) $(call ccap_missing,$(OUT)/overlay/snap/snap,png)
	$(BIN)/ccap-snap $(THREADS) $(FLAGS) $(SNAP_FLAGS) $< -o $@ --mattes $(OUT)/mattes --svg $(OUT)/svg --overlay $(OUT)/overlay/snap

clean:
	rm -rf $(OUT)
