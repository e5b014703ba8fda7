# Shortcuts; the scripts do the work (and install what is missing).
.PHONY: build run test format
build:
	bash scripts/build.sh
run:
	bash scripts/run.sh
test:
	bash scripts/test.sh
format:
	git ls-files '*.cc' '*.h' | xargs clang-format -i
