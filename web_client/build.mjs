// Builds dist/, what `flexistickers serve` serves at /: the app's own files as they are (plain ES
// modules, no bundler) and, from the npm package, the parts of three.js the app imports plus the
// Draco decoder. Nothing is fetched at run time from anywhere but our server.
import {cpSync, existsSync, mkdirSync, readFileSync, rmSync, writeFileSync} from 'node:fs';
import {dirname, join} from 'node:path';
import {fileURLToPath} from 'node:url';

const root = dirname(fileURLToPath(import.meta.url));
const three = join(root, 'node_modules', 'three');
const dist = join(root, 'dist');
if (!existsSync(join(three, 'package.json')) || !existsSync(join(root, 'node_modules', 'three-mesh-bvh', 'package.json'))) {
  console.error('web_client: three.js / three-mesh-bvh are not installed: run `npm ci --prefix web_client` first');
  process.exit(1);
}
const version = JSON.parse(readFileSync(join(three, 'package.json'), 'utf8')).version;

rmSync(dist, {recursive: true, force: true});
mkdirSync(dist, {recursive: true});
for (const f of ['index.html', 'style.css']) cpSync(join(root, f), join(dist, f));
cpSync(join(root, 'src'), join(dist, 'src'), {recursive: true});

// three.js: the core module and the addons the app uses, with the addons' own imports.
const vendor = join(dist, 'vendor', 'three');
const files = [
  'build/three.module.js',
  'build/three.core.js',
  'examples/jsm/controls/OrbitControls.js',
  'examples/jsm/loaders/GLTFLoader.js',
  'examples/jsm/loaders/DRACOLoader.js',
  'examples/jsm/utils/BufferGeometryUtils.js',
  'examples/jsm/utils/SkeletonUtils.js',
  'examples/jsm/libs/draco/gltf/draco_decoder.js',
  'examples/jsm/libs/draco/gltf/draco_decoder.wasm',
  'examples/jsm/libs/draco/gltf/draco_wasm_wrapper.js',
  'LICENSE',
];
for (const f of files) {
  const target = join(vendor, f);
  mkdirSync(dirname(target), {recursive: true});
  cpSync(join(three, f), target);
}
// three-mesh-bvh: bounding-volume hierarchies for fast raycasts (picking, marker occlusion).
const bvh = join(root, 'node_modules', 'three-mesh-bvh');
for (const f of ['build/index.module.js', 'LICENSE']) {
  const target = join(dist, 'vendor', 'three-mesh-bvh', f);
  mkdirSync(dirname(target), {recursive: true});
  cpSync(join(bvh, f), target);
}
writeFileSync(join(dist, 'version.json'), JSON.stringify({three: version, built: new Date().toISOString()}) + '\n');
console.log(`web_client: dist/ built (three.js ${version})`);
