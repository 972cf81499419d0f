# The manual as a site: `mkdocs build -f docs/mkdocs.yml` (mkdocs 1.6; scripts/test-all
# builds it with --strict, so a page missing from the navigation or a link to a missing page
# fails the tests, and lychee checks every link and anchor of the Markdown).
site_name: skyroad C-UTM
docs_dir: .
site_dir: ../target/book
exclude_docs: |
  mkdocs.yml
nav:
  - Contents: index.md
  - Commands:
      - commands.md
      - Command reference: cli-reference.md
  - The city file: city-format.md
  - How a graph is built: building-a-graph.md
  - Real cities: real-cities.md
  - graph.bin: graph-format.md
  - The firmware library: firmware.md
  - Reserving in time: reservations.md
  - The serial protocol: protocol.md
  - Signing and restoring: trust.md
  - The boards: boards.md
  - The tools people fly with: interop.md
  - Performance: performance.md
  - What the test command runs: testing.md
  - Changes: changelog.md
