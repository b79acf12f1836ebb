// Copies the addon cargo built (target/release/libwindward_node.so, .dylib or .dll) to
// windward.node beside the plugin: `npm run build` runs it after `cargo build`.
'use strict'
const fs = require('fs')
const path = require('path')
const { execFileSync } = require('child_process')

const root = path.resolve(__dirname, '..', '..', '..')
const meta = JSON.parse(execFileSync('cargo', ['metadata', '--format-version', '1', '--no-deps'],
  { cwd: root, encoding: 'utf8' }))
const dir = path.join(meta.target_directory, 'release')
const names = ['libwindward_node.so', 'libwindward_node.dylib', 'windward_node.dll']
const built = names.map((n) => path.join(dir, n)).find((p) => fs.existsSync(p))
if (!built) {
  console.error(`error: no windward_node library in ${dir}; run cargo build --release -p windward-node`)
  process.exit(1)
}
fs.copyFileSync(built, path.join(__dirname, '..', 'windward.node'))
console.log(`windward.node from ${built}`)
