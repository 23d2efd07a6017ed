"""Building answers: the JSON body (`json_body`), strand files and ZIPs (`strand_files`),
the fields and headers every strand answer carries (`fields`), debug images
(`debug_images`)."""
