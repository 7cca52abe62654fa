// What the viewer page needs from three.js, as one global (window.CorpusThree).
// Bundled into corpus_tools/viewer/assets/three-gltf.min.js by
// tools/build_viewer_bundle.py (named imports, so esbuild keeps only what is used).
import {
  AmbientLight,
  AnimationMixer,
  Box3,
  Color,
  DirectionalLight,
  LoopOnce,
  PerspectiveCamera,
  Scene,
  Vector3,
  WebGLRenderer,
} from "three";
import { GLTFLoader } from "three/examples/jsm/loaders/GLTFLoader.js";

window.CorpusThree = {
  AmbientLight,
  AnimationMixer,
  Box3,
  Color,
  DirectionalLight,
  LoopOnce,
  PerspectiveCamera,
  Scene,
  Vector3,
  WebGLRenderer,
  GLTFLoader,
};
