# The documentation site: `make docs` builds it into build/site (warnings are errors).
site_name: iltl
site_description: Control under iLTL (LTL over beliefs) constraints in POMDPs
docs_dir: docs
strict: true
# Pages as page.html: the built site also browses from file:// (search needs a server).
use_directory_urls: false
# The hooks and the griffe extension: read by the build, not pages of the site.
exclude_docs: |
  hooks/


theme:
  name: material
  font: false          # no Google Fonts: the site renders offline
  features:
    - navigation.tabs
    - navigation.sections
    - navigation.top
    - navigation.footer
    - search.highlight
    - content.code.copy
  palette:
    scheme: default
    primary: indigo

hooks:
  - docs/hooks/site.py

markdown_extensions:
  - toc:
      permalink: true
  - tables
  - admonition
  - attr_list
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.details

plugins:
  - search
  - mkdocs-jupyter:
      include: ["notebooks/*.ipynb"]
      execute: false          # notebooks/build.py has executed them; show its outputs
      allow_errors: false
      include_source: false
      include_requirejs: false
      cache: false
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            extensions:
              - docs/hooks/griffe_roles.py:SphinxRoles
            show_source: false
            show_root_heading: false
            show_root_toc_entry: false
            heading_level: 2
            members_order: source
            filters: ["!^_"]
            merge_init_into_class: true
            separate_signature: true
            show_signature_annotations: true
            signature_crossrefs: false
            show_symbol_type_heading: true
            show_symbol_type_toc: true

nav:
  - Home: index.md
  - Guide:
      - architecture.md
      - models.md
      - file-format.md
      - domains.md
      - corrections.md
      - language.md
      - automata.md
      - hoa.md
      - diagrams.md
      - product-and-policies.md
      - exact-verification.md
      - montecarlo-verification.md
      - learner.md
      - pomcp.md
      - solver.md
      - cli.md
  # Filled by docs/hooks/site.py with the executed notebooks of docs/notebooks/.
  - Notebooks: []
  - API reference:
      - api/index.md
      - toolkit:
          - api/toolkit/index.md
          - api/toolkit/model.md
          - api/toolkit/cassandra.md
          - api/toolkit/prism.md
          - api/toolkit/belief.md
          - api/toolkit/simulate.md
          - api/toolkit/domains.md
          - api/toolkit/product.md
          - api/toolkit/policy.md
          - api/toolkit/learner.md
          - api/toolkit/learned.md
          - api/toolkit/sampler.md
          - api/toolkit/pbvi.md
          - api/toolkit/alphavectors.md
          - api/toolkit/pomcp.md
          - api/toolkit/evaluate.md
          - api/toolkit/finite_mdp.md
          - api/toolkit/errors.md
          - api/toolkit/checks.md
          - api/toolkit/fileio.md
          - api/toolkit/demo.md
          - api/toolkit/cli.md
      - automata:
          - api/automata/index.md
          - api/automata/formula.md
          - api/automata/propositions.md
          - api/automata/syntax.md
          - api/automata/labels.md
          - api/automata/semantics.md
          - api/automata/transform.md
          - api/automata/translator.md
          - api/automata/ldba.md
          - api/automata/reductions.md
          - api/automata/simplex.md
          - api/automata/bdd.md
          - api/automata/hoa.md
          - api/automata/draw.md
          - api/automata/families.md
      - verification:
          - api/verification/index.md
          - api/verification/exact.md
          - api/verification/montecarlo.md
          - api/verification/stats.md
          - api/verification/result.md
          - api/verification/report.md
          - api/verification/refine.md
          - api/verification/graph.md
          - api/verification/mdp.md
          - api/verification/export.md
          - api/verification/storm.md
