"""GL (moderngl) backend; see renderer.gl.frame."""
