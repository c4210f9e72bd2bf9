from tbi_env.cli import main

raise SystemExit(main())
