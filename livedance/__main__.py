from livedance.cli import main

raise SystemExit(main())
