"""drake-sa's test suite; its folders mirror the package's."""
