// Load GLB files with three.js's GLTFLoader and its MeshoptDecoder, as a web viewer does.
// Usage: node three_tracks.mjs THREE_DIR FILE...  ->  one JSON line per file:
//   {"file", "animations": [{"name", "tracks": [{"name", "times", "values"}]}]}
// THREE_DIR is the npm package folder of `three` (ES modules ignore NODE_PATH).
import fs from "fs";
import path from "path";
import { pathToFileURL } from "url";

const [threeDir, ...files] = process.argv.slice(2);
const lib = (p) => import(pathToFileURL(path.join(threeDir, p)).href);
const { GLTFLoader } = await lib("examples/jsm/loaders/GLTFLoader.js");
const { MeshoptDecoder } = await lib("examples/jsm/libs/meshopt_decoder.module.js");

for (const file of files) {
  const bytes = fs.readFileSync(file);
  const buffer = bytes.buffer.slice(bytes.byteOffset, bytes.byteOffset + bytes.byteLength);
  const loader = new GLTFLoader().setMeshoptDecoder(MeshoptDecoder);
  const gltf = await new Promise((resolve, reject) => loader.parse(buffer, "", resolve, reject));
  const animations = gltf.animations.map((clip) => ({
    name: clip.name,
    tracks: clip.tracks.map((t) => ({
      name: t.name, times: Array.from(t.times), values: Array.from(t.values),
    })),
  }));
  console.log(JSON.stringify({ file, animations }));
}
