"""Files: output paths tried before any work (:mod:`.probe`), one run per folder (:mod:`.lock`),
JSON and CSV written atomically (:mod:`.writers`) and gains files (:mod:`.gains`)."""
