"""Vision components (mask encoder, renderer). Import ``spconv_shim`` before using spconv on a CPU."""
