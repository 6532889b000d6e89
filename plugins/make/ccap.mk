# ccap as a Make pipeline: each stage re-runs only when its inputs changed, so an artist can edit
# an intermediate file (CENTERS.json, PINS.json) and run `make` again to redo only what follows.
#
#   make -f plugins/make/ccap.mk RIG=data/sample/rig.json OUT=out/sample [BIN=build/tools] [PINS=pins.json] [J=0]
#
# Results: $(OUT)/snapped.json, $(OUT)/mattes/, $(OUT)/svg/, and the pictures in $(OUT)/overlay/<stage>/.
RIG  ?= data/sample/rig.json
OUT  ?= out/sample
BIN  ?= build/tools
J    ?= 0
PINS ?=
FLAGS ?= -j $(J)

.PHONY: all label pretrack solve snap clean
all: snap
label: $(OUT)/shot.json
pretrack: $(OUT)/centers.json
solve: $(OUT)/solved.json
snap: $(OUT)/snapped.json

$(OUT)/shot.json: $(RIG)
	@mkdir -p $(OUT)
	$(BIN)/ccap-label $(FLAGS) $(RIG) -o $@ --overlay $(OUT)/overlay/label

$(OUT)/centers.json: $(OUT)/shot.json
	$(BIN)/ccap-pretrack $(FLAGS) $< -o $@ --fields $(OUT)/fields --overlay $(OUT)/overlay/pretrack

# With pins, the previous solve is the starting point (the paper's re-solve after an adjustment).
$(OUT)/solved.json: $(OUT)/shot.json $(OUT)/centers.json $(PINS)
	$(BIN)/ccap-solve $(FLAGS) $(OUT)/shot.json --centers $(OUT)/centers.json --fields $(OUT)/fields -o $@ \
	  $(if $(PINS),--pins $(PINS)) $(if $(and $(PINS),$(wildcard $@)),--init $@) --overlay $(OUT)/overlay/solve

$(OUT)/snapped.json: $(OUT)/solved.json
	$(BIN)/ccap-snap $(FLAGS) $< -o $@ --mattes $(OUT)/mattes --svg $(OUT)/svg --overlay $(OUT)/overlay/snap

clean:
	rm -rf $(OUT)
