# SSMA entry points. `make scenario` and `make test` are the README's two commands.
SHELL := /bin/bash
ARGS ?=

.PHONY: setup build scenario test bench clean help

help:
	@echo "make scenario   set up (first use), build, run the default headless scenario -> results/latest/"
	@echo "make test       set up, build, run every test; prints 'N passed, N failed'"
	@echo "make bench      run the benchmark scripts and print their figures"
	@echo "make setup      only the idempotent set-up and Release build"

setup:
	@scripts/setup.sh

build: setup

scenario: setup
	@scripts/ssma scenario $(ARGS)

test: setup
	@scripts/run_tests.sh

bench: setup
	@scripts/bench.sh $(ARGS)

clean:
	rm -rf build devel
