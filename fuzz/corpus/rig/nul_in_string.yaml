name: "a\0b"
joints: []
