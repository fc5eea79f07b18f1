site_name: aam-vcg-env
site_description: Multistage VCG corridor allocation for Advanced Air Mobility, as a PettingZoo environment
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
nav:
  - Home: index.md
  - Design: design.md
  - API reference: api.md
  - Environment: environment.md
  - Reinforcement learning: rl.md
  - Studies: studies.md
  - Streams: streams.md
  - P6 and passing orders: strategyproof.md
  - Modelling choices: modelling.md
  - Reliability: reliability.md
  - Performance: performance.md
  - History:
      - Performance log: history/performance-log.md
      - Studies log: history/studies-log.md
exclude_docs: |
  tutorial.py
validation:
  omitted_files: warn
  absolute_links: warn
  # links to folders of the repository (benchmarks/results/.../): checked by tests/test_docs_links.py
  unrecognized_links: info
  anchors: warn
  # links from the pages to the repository's own files outside docs/ (README.md, benchmarks/,
  # tests/) are not pages of the site; tests/test_docs_links.py checks that every one of them exists
  not_found: info
markdown_extensions:
  - tables
  - toc:
      permalink: true
      slugify: !!python/object/apply:pymdownx.slugs.slugify {kwds: {case: lower}}
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            members_order: source
            merge_init_into_class: true
            show_signature_annotations: true
            separate_signature: true
            show_if_no_docstring: true
            filters: ["!^_"]
