from gripmpc.cli import main

raise SystemExit(main())
