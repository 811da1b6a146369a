from headd.cli import main

raise SystemExit(main())
