from robodance.cli import main

raise SystemExit(main())
