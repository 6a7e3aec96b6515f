# hopbot: `make demo` plans the paper's hop, `make test` runs every test.
# Both set up .venv/ first, so they work on a fresh machine with Python 3.11.
PY      := .venv/bin/python
HOPBOT  := .venv/bin/hopbot
STAMP   := .venv/.installed

.PHONY: demo test venv clean

$(STAMP): host/pyproject.toml
	python3 -m venv .venv
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e 'host[test]'
	touch $(STAMP)

venv: $(STAMP)

demo: $(STAMP)
	mkdir -p out
	# Exit 1 means "plan written, some limit broken": the summary lists them.
	$(HOPBOT) plan -o out/plan.json; status=$$?; \
	  if [ $$status -gt 1 ]; then exit $$status; fi
	$(HOPBOT) plan --method paper -o out/plan-paper.json; status=$$?; \
	  if [ $$status -gt 1 ]; then exit $$status; fi
	$(HOPBOT) report out/plan.json -o out/figures
	$(HOPBOT) report out/plan-paper.json -o out/figures-paper

test: $(STAMP)
	$(PY) -m pytest -q tests

clean:
	rm -rf out .venv
