# relmo behind a lab intranet: docker compose -f docker/compose.yml up -d
services:
  relmo:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    image: relmo:latest
    ports:
      - "8080:8080"
    volumes:
      - relmo-data:/data
    environment:
      RELMO__SERVER__ADDR: "0.0.0.0:8080"
      RELMO__STORE__DATA_DIR: "/data"
      RELMO__LOG__FORMAT: "json"
      # RELMO__SERVER__API_KEY: "change-me"     # require x-api-key for writes
      # RELMO__SERVER__CORS_ORIGINS: '["http://viewer.lab:3000"]'
    stop_grace_period: 15s
    restart: unless-stopped
volumes:
  relmo-data:
