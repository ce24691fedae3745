# Cross-part pieces: the demo.
.PHONY: demo-run
demo-run: $(ALL_TARGETS)
	@tools/demo.sh
DEMO_TARGETS += demo-run

# Real-kernel tests under QEMU: `make test-vm`.
-include tests/vm/vm.mk
