"""File formats: glTF 2.0 (quatbatch.io.gltf, optional extra [gltf]) and BVH (quatbatch.io.bvh)."""
