# Publishes the static site (the game, the study pages and the researcher's guide) to GitHub Pages on every push to
# main. The site uses relative URLs, so it works under https://OWNER.github.io/REPO/.
name: pages
on:
  push:
    branches: [main]
  workflow_dispatch:
permissions:
  contents: read
  pages: write
  id-token: write
concurrency:
  group: pages
  cancel-in-progress: true
jobs:
  build:
    runs-on: ubuntu-latest
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-node@v4
        with:
          node-version: 20
      - name: Build the site (release, wasm-opt)
        run: |
          source scripts/lib.sh
          ensure_wasm_target
          ensure_wasm_bindgen_cli
          ensure_node_packages
          ensure_trunk
          cargo build --locked --bin sa
          scripts/build-guide.sh target/guide
          build_jspsych_demo
          trunk build --release --locked
      - uses: actions/upload-pages-artifact@v3
        with:
          path: dist
  deploy:
    needs: build
    runs-on: ubuntu-latest
    environment:
      name: github-pages
      url: ${{ steps.deployment.outputs.page_url }}
    steps:
      - id: deployment
        uses: actions/deploy-pages@v4
