# Bake every sample pair <name>_low.obj + <name>_high.ply into $(OUT)/ with make -j.
#
#   make -C sample_assets -j2                  # bake all pairs (after make venv)
#   make -C sample_assets -j2 SIZE=512 FORMAT=png
#   touch sample_assets/drum_high.ply && make -C sample_assets -j2   # rebakes drum only
#
# Each bake writes a dependency file ($(OUT)/<name>.d, from `bakecli bake --depfile`) that
# says which inputs its maps were made from: the meshes, the files they bring (material
# libraries, textures, glTF buffers, USD layers), and the --config file when CONFIG is set. The .d files are included below, so make rebuilds a pair's maps when any
# of them changes, and only that pair's. Writes are atomic: an interrupted bake leaves
# the old maps (or none), never half a file.

BAKECLI ?= ../.venv/bin/bakecli
SRC ?= .
OUT ?= out
SIZE ?= 1024
SAMPLES ?= 4
FORMAT ?= exr
MAPS ?= normal-object,normal-tangent,height
CONFIG ?=
BAKEFLAGS ?=

# Pairs laid out over UDIM tiles, baked with --udim, and their tiles: one map per tile,
# OUT/<low stem>_<map>.<tile>.<format>
UDIM_PAIRS ?= column
TILES_column ?= 1001 1002 1003

comma := ,
ALL_NAMES := $(patsubst $(SRC)/%_low.obj,%,$(wildcard $(SRC)/*_low.obj))
UDIM_NAMES := $(filter $(UDIM_PAIRS),$(ALL_NAMES))
NAMES := $(filter-out $(UDIM_PAIRS),$(ALL_NAMES))
MAP_FILES := $(subst -,_,$(subst $(comma), ,$(MAPS)))
# the maps of pair %, as bakecli names them: OUT/<low stem>_<map>.<format>
PAIR_MAPS = $(foreach m,$(MAP_FILES),$(OUT)/$(1)_low_$(m).$(FORMAT))
# the maps of UDIM pair $(1): every tile's
UDIM_MAPS = $(foreach t,$(TILES_$(1)),$(foreach m,$(MAP_FILES),$(OUT)/$(1)_low_$(m).$(t).$(FORMAT)))

.PHONY: all clean
all: $(foreach n,$(NAMES),$(call PAIR_MAPS,$(n))) \
     $(foreach n,$(UDIM_NAMES),$(call UDIM_MAPS,$(n)))

# One recipe makes all the maps of a pair (a pattern rule with several targets).
$(call PAIR_MAPS,%): $(SRC)/%_low.obj $(SRC)/%_high.ply
	$(BAKECLI) -q bake $(SRC)/$*_low.obj $(SRC)/$*_high.ply -o $(OUT) --size $(SIZE) \
	  --samples $(SAMPLES) --format $(FORMAT) --maps $(MAPS) \
	  $(if $(CONFIG),--config $(CONFIG)) $(BAKEFLAGS) --depfile $(OUT)/$*.d

# One recipe makes every tile's maps of a UDIM pair (a pattern rule, so its targets are
# made together, as the pairs' rule above).
define UDIM_RULE
$(subst /$(1)_low_,/%_low_,$(call UDIM_MAPS,$(1))): $(SRC)/%_low.obj $(SRC)/%_high.ply
	$$(BAKECLI) -q bake $(SRC)/$$*_low.obj $(SRC)/$$*_high.ply -o $(OUT) --udim \
	  --size $(SIZE) --samples $(SAMPLES) --format $(FORMAT) --maps $(MAPS) \
	  $$(if $(CONFIG),--config $(CONFIG)) $(BAKEFLAGS) --depfile $(OUT)/$$*.d
endef
$(foreach n,$(UDIM_NAMES),$(eval $(call UDIM_RULE,$(n))))

clean:
	rm -rf $(OUT)

-include $(NAMES:%=$(OUT)/%.d) $(UDIM_NAMES:%=$(OUT)/%.d)
